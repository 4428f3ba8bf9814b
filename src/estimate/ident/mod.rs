//! System identification from routine data, apart from the stiction methods that use it:
//! ARX/ARMAX models of the linear part ([`arx`], used by the model-based method), FOPTD
//! process fits ([`foptd`]) and the PI law from OP and error ([`pi`]), both used by tune.

pub mod arx;
pub mod foptd;
pub mod pi;
