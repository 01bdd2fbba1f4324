//! `lbic-experiments`: the pipeline of Ma et al. (2023) as a library, under every front
//! end (the `lbic` command line, the Python package, a hardware front end).
//!
//! Every stage is a plain function over a typed options struct, returning a typed outcome
//! and writing its files into its output folder (atomically; long stages resume):
//!
//! | stage | call | paper |
//! |---|---|---|
//! | system identification | [`sysid::run_sysid`] | Sect. 3.1 |
//! | ILC labels (p_ydes -> references -> ILC) | [`ilc::run_ilc`] (with [`labels`]) | Sect. 3.2 |
//! | CNN training | [`train::run_train`] | Sect. 3.3 |
//! | evaluation (ILC / FF / LBIC) | [`evaluate::run_evaluate`] | Sect. 4.1, Fig. 4-5 |
//! | interception trials | [`intercept::run_intercept`] | Sect. 4.2, Fig. 7-9 |
//! | the whole reproduction | [`reproduce::run_reproduce`] | all, Fig. 10 |
//!
//! Around them: the plant factory ([`plant`]), the one implementation of the paper's
//! eq. (8) ([`metric`]), the labelled data set on disk, written and read in one place
//! ([`labels::store`]), the paper's reported figures ([`paper`]), progress reporting
//! ([`progress`]) and the speed figures ([`bench`]). Figures (PNG) are the front ends'
//! business: the stages return what they need.

pub mod baseline;
pub mod bench;
pub mod evaluate;
pub mod files;
pub mod hardware;
pub mod ilc;
pub mod intercept;
pub mod labels;
pub mod metric;
pub mod paper;
pub mod parallel;
pub mod plant;
pub mod progress;
pub mod reproduce;
pub mod scene;
pub mod sysid;
pub mod train;

pub use plant::{PlantKind, make_plant, sim_plant};
pub use progress::{Progress, Silent};
pub use scene::Scene;
