//! SAH k-d tree.
