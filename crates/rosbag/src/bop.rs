//! BOP
