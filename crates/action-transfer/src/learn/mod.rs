//! Learning: tile-coded Q-learning with relevance-weighted epsilon-greedy
//! exploration, and learning curves evaluated on the true model.

mod coding;
mod curve;
pub mod model;
mod qlearning;
mod schedule;

pub use coding::{ActionCoding, Kernel};
pub use curve::{LearningCurve, PolicyEvaluator, learning_curve};
pub use qlearning::{QLearner, QLearning, QTable, StepHook, argmax, max_f32};
pub use schedule::Schedule;
