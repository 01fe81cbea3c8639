//! `boxes`: box A against box B.
