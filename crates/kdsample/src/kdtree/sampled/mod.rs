//! Building from a sample: the sample's top decided, every primitive scattered through it
//! (`scatter`), its splits checked against the full set (`check`), the bottoms built (`guided`); and
//! the thesis's refill of a sample's tree (`refill`), with the older refine of its leaves (`refine`).

pub mod check;
pub mod refill;
pub mod refine;
