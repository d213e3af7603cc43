//! Action transfer: the Theorem 1 bound, and randomized task perturbation
//! (RTP) — model-based, and learned inside the auxiliary run over any
//! [`Task`](crate::learn::Task).

mod box_regions;
pub mod diagnostics;
pub mod quality;
mod readmit;
mod rtp;
mod solver;
mod theorem1;

pub use box_regions::BoxRegions;
pub use readmit::{
    Readmission, admit_whole_groups, excluded_whole_groups, experiment_readmitting_curve, readmit_key,
    readmitting_curve, readmitting_exploration, readmitting_learner,
};
pub(crate) use rtp::learned_own_set;
pub use rtp::{
    AuxiliaryResult, AuxiliaryRtp, ExactRtp, FixedFeatures, FixedSet, FixedStates, Perturbable, Perturbed,
    PerturbedTables, Rtp, ValueRange, learn_auxiliary, learn_auxiliary_vector, rtp_exact,
};
pub use solver::{ExactSolutions, Method, Solver, Transferred, transferred_sets};
pub use theorem1::{StructureError, TransferLoss, dissimilarity, theorem1_bound, transfer_loss};
