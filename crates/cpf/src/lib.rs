//! `cpf`: filters (being written).
