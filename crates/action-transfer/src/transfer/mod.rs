//! Action transfer: action sets, relevance, the Theorem 1 bound, and
//! randomized task perturbation (RTP).

mod action_set;
pub mod rtp;
pub mod theorem1;

pub use action_set::{ActionSet, ActionSetError};
pub use rtp::{AuxiliaryResult, PerturbedTask, Rtp, ValueRange, learn_auxiliary, rtp_exact};
pub use theorem1::{TransferLoss, dissimilarity, outcome_value_vectors, theorem1_bound, transfer_loss};
