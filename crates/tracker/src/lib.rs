//! `tracker`: rigid-body tracking with the CPF (being written).
