//! Learning: Q-learning with relevance-weighted epsilon-greedy exploration,
//! generic over the environment ([`Task`]) and the value representation
//! ([`ActionValues`]), and learning curves scored externally (exactly on a
//! model, or by Monte Carlo).

mod coding;
mod curve;
mod evaluate;
mod qlearning;
mod schedule;
mod task;
mod values;

pub use coding::{ActionCoding, Kernel, MAX_DEGREE, Polynomial, coordinates, legendre};
pub(crate) use curve::task_curve;
pub use curve::{
    BestSoFar, LearningCurve, learning_curve, record_curve, record_curve_until, record_curve_vector_until,
};
pub use evaluate::{
    Evaluation, Evaluator, MonteCarlo, MonteCarloEvaluator, PolicyEvaluator, ValueEstimate, monte_carlo_value,
};
pub(crate) use qlearning::EveryEpisodes;
pub use qlearning::{Experience, Observer, QLearner, QLearning, VisitAlpha};
pub use schedule::Schedule;
pub use task::Task;
pub use values::{
    ActionValues, ActiveFeatures, Copies, Greedy, HeldTargets, MAX_TILINGS, QStack, QTable, Readmit,
    Separate, StateTiles, StateTiling, TileCursor, TiledQ, Tiler, argmax,
};
