//! The plan of a Figure 8 experiment: its curves, their runs as numbered
//! jobs, and the shards that split the jobs between machines.

use crate::error::ParamError;

/// One curve of the experiment: an action set learned `runs` times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum CurveId {
    /// **F**: the full action set.
    Full,
    /// **O**: the primary task's own (optimal) set, an oracle.
    Own,
    /// **T**: regular transfer from auxiliary task `i`.
    Regular(usize),
    /// **R**: RTP transfer from auxiliary task `i`.
    Rtp(usize),
    /// **X**: a random subset of RTP's size, for auxiliary task `i`.
    RandomSubset(usize),
    /// **T+**: regular transfer from auxiliary task `i`, learned with
    /// re-admission of the excluded actions.
    RegularReadmitting(usize),
    /// **R+**: RTP transfer from auxiliary task `i`, learned with
    /// re-admission of the excluded actions.
    RtpReadmitting(usize),
}

impl CurveId {
    /// The name used in files and reports: `F`, `O`, `T-aux_a`, `R-aux_a`,
    /// `X-aux_a`, `T+-aux_a`, `R+-aux_a` (the auxiliary task's name after
    /// the dash).
    pub fn name(&self, aux_names: &[String]) -> String {
        match *self {
            CurveId::Full => "F".into(),
            CurveId::Own => "O".into(),
            CurveId::Regular(i) => format!("T-{}", aux_names[i]),
            CurveId::Rtp(i) => format!("R-{}", aux_names[i]),
            CurveId::RandomSubset(i) => format!("X-{}", aux_names[i]),
            CurveId::RegularReadmitting(i) => format!("T+-{}", aux_names[i]),
            CurveId::RtpReadmitting(i) => format!("R+-{}", aux_names[i]),
        }
    }

    /// The auxiliary task the curve's set comes from, if any.
    pub fn auxiliary(&self) -> Option<usize> {
        match *self {
            CurveId::Full | CurveId::Own => None,
            CurveId::Regular(i)
            | CurveId::Rtp(i)
            | CurveId::RandomSubset(i)
            | CurveId::RegularReadmitting(i)
            | CurveId::RtpReadmitting(i) => Some(i),
        }
    }

    /// Whether the curve learns with re-admission of excluded actions.
    pub fn readmits(&self) -> bool {
        matches!(self, CurveId::RegularReadmitting(_) | CurveId::RtpReadmitting(_))
    }
}

/// Which curves an experiment has and how many runs each.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    /// Names of the auxiliary tasks, in order.
    pub aux_names: Vec<String>,
    /// Whether each auxiliary task also gets a random-subset curve.
    pub random_subset: bool,
    /// Whether each auxiliary task also gets re-admitting curves (T+, R+).
    pub readmit: bool,
    /// Runs per curve.
    pub runs: usize,
}

impl Plan {
    /// Every curve, in job order: F, O, then per auxiliary task T, R (and
    /// X, and T+, R+).
    ///
    /// ```
    /// use action_transfer::experiment::{CurveId, Plan};
    /// let plan = Plan { aux_names: vec!["a".into(), "b".into()], random_subset: false, readmit: false, runs: 3 };
    /// let names: Vec<String> = plan.curves().iter().map(|c| c.name(&plan.aux_names)).collect();
    /// assert_eq!(names, ["F", "O", "T-a", "R-a", "T-b", "R-b"]);
    /// assert_eq!(plan.job(CurveId::Rtp(1), 2), 5 * 3 + 2);
    /// let plan = Plan { readmit: true, ..plan };
    /// assert_eq!(plan.curves().len(), 10);
    /// assert_eq!(plan.curve("R+-b"), Some(CurveId::RtpReadmitting(1)));
    /// ```
    pub fn curves(&self) -> Vec<CurveId> {
        let mut ids = vec![CurveId::Full, CurveId::Own];
        for i in 0..self.aux_names.len() {
            ids.push(CurveId::Regular(i));
            ids.push(CurveId::Rtp(i));
            if self.random_subset {
                ids.push(CurveId::RandomSubset(i));
            }
            if self.readmit {
                ids.push(CurveId::RegularReadmitting(i));
                ids.push(CurveId::RtpReadmitting(i));
            }
        }
        ids
    }

    /// The job number of run `run` of `curve`: its position in
    /// [`curves`](Self::curves) times `runs`, plus `run`, so that shards
    /// (which take job numbers modulo their count) split every curve evenly.
    pub fn job(&self, curve: CurveId, run: usize) -> usize {
        let position = self
            .curves()
            .iter()
            .position(|&c| c == curve)
            .expect("a curve of the plan");
        position * self.runs + run
    }

    /// The curve named `name`, if the plan has it.
    pub fn curve(&self, name: &str) -> Option<CurveId> {
        self.curves()
            .into_iter()
            .find(|c| c.name(&self.aux_names) == name)
    }
}

/// A shard `I/N`: the jobs whose number is `I` modulo `N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, from 0.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N` with `0 <= I < N`.
    ///
    /// ```
    /// use action_transfer::experiment::Shard;
    /// assert_eq!(Shard::parse("1/3").unwrap(), Shard { index: 1, count: 3 });
    /// assert!(Shard::parse("3/3").is_err() && Shard::parse("x").is_err());
    /// ```
    pub fn parse(text: &str) -> Result<Self, ParamError> {
        let bad = || ParamError::new("shard", format!("takes I/N with 0 <= I < N, found {text:?}"));
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// Whether this shard owns job `job`.
    pub fn owns(&self, job: usize) -> bool {
        job % self.count == self.index
    }
}
