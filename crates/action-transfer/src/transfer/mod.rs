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
    Readmission, experiment_readmitting_curve, readmit_key, readmitting_curve, readmitting_exploration,
    readmitting_learner,
};
pub use rtp::{
    AuxiliaryResult, AuxiliaryRtp, ExactRtp, FixedFeatures, FixedSet, FixedStates, Perturbable, Perturbed,
    PerturbedTables, Rtp, ValueRange, learn_auxiliary, learn_auxiliary_vector, learned_own_set, rtp_exact,
    rtp_exact_with,
};
pub use solver::{ExactSolutions, Method, Solver, Transferred, transferred_sets};
pub use theorem1::{
    StructureError, TransferLoss, dissimilarity, outcome_value_vectors, restricted_loss, theorem1_bound,
    transfer_loss,
};
