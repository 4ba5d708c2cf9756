//! The planners of the paper's Table I on a [`Scene`], built with the riskcone API only.
//!
//! [`Planner::builder`] turns a scene, a [`Method`] and [`PlannerOptions`] into a compiled
//! [`Planner`];
//! [`solve()`] runs a backend on it and gives a [`PlanResult`]; [`montecarlo::evaluate`] checks a
//! plan by the paper's VRate and by the joint collision probability (SPEC.md section 4).
//!
//! The pieces, one job each:
//! - [`ego`]: the ego's double integrator, the authors' diamond limits and the objective;
//! - [`obstacles`]: per (obstacle, step) the uncertain polytope of face coefficients, estimated
//!   from the sampled poses (chance and CVaR planners) or the scenario box (Ahn et al.);
//! - [`solve`](mod@solve): solve and read the plan back in world coordinates;
//! - [`montecarlo`]: VRate, penetration depth, collision probability;
//! - [`allocation`]: iterative risk allocation over steps, obstacles and modes (beyond the
//!   paper's uniform split), on top of [`PlannerBuilder::allocation`];
//! - [`diagnose`]: why a planner is infeasible (blocking obstacle, mode and step, the room
//!   missing, the smallest eps that would do).
//!
//! ```no_run
//! use riskcone::planners::{solve, default_solver, Method, Planner};
//! use riskcone::scene::{synthetic, Scene};
//! let scene = synthetic::generate(0, &Default::default()).unwrap();
//! let planner = Planner::builder(&scene, Method::Mta).build().unwrap();
//! let result = solve(&planner, &*default_solver(), &Default::default()).unwrap();
//! println!("{} cost {:?}", result.method, result.cost);
//! ```

pub mod allocation;
pub mod diagnose;
pub mod ego;
pub mod montecarlo;
pub mod obstacles;
pub mod solve;

pub use solve::{
    default_solve_options, default_solver, default_threads, solve, solve_planned, PlanResult,
};

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector2;
use riskcone_backends::ReusedLpBounds;
use riskcone_dsl::compile::reachability::{BoundOracleFactory, IntervalBounds};
use riskcone_dsl::compile::simplex::SimplexBounds;
use riskcone_dsl::compile::Compilation;
use riskcone_dsl::risk::{
    AvoidSpec, BigM, JointAllocation, MeanBound, MomentBeta, Moments, RiskKind,
};
use riskcone_dsl::Trajectory;
use riskcone_dsl::{CompileOptions, ConeProgram, Disjunction, Model, ModelError, StatementId};
use riskcone_planning::{FaceConvention, Frame};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::scene::{Scene, SceneError};

/// Errors of building, solving or evaluating a planner.
#[derive(Debug, Error)]
pub enum PlannerError {
    /// The scene is inconsistent.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The model could not be built or compiled.
    #[error("model: {0}")]
    Model(#[from] ModelError),
    /// Face geometry failed (bad pose, no samples).
    #[error("geometry: {0}")]
    Planning(#[from] riskcone_planning::PlanningError),
    /// Moments could not be estimated.
    #[error("moments: {0}")]
    Uncertainty(#[from] riskcone_dsl::uncertainty::UncertaintyError),
    /// A risk constant is undefined (beta outside (0, 1)).
    #[error("risk constants: {0}")]
    Constants(#[from] riskcone_dsl::risk::ConstantsError),
    /// The backend could not run.
    #[error("solver: {0}")]
    Solver(#[from] riskcone_backends::SolverError),
    /// Monte Carlo validation failed.
    #[error("validation: {0}")]
    Validate(#[from] riskcone_validate::ValidateError),
    /// The scene's dynamics are not the planar double integrator the planners need.
    #[error("scene dynamics: {0}")]
    Dynamics(String),
    /// A risk allocation or diagnosis request that does not apply (e.g. allocating the risk of
    /// the scenario planner, which has none) or has bad settings.
    #[error("allocation: {0}")]
    Allocation(String),
}

/// The planners of Table I (SPEC.md section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Chance constraints, estimated moments trusted.
    Mta,
    /// Chance constraints, moments robustified (Theorem 1).
    Mra,
    /// CVaR constraints, estimated moments trusted.
    Cvar,
    /// CVaR constraints, moments robustified.
    Cvarr,
    /// The scenario approach of Ahn et al. 2022: avoid the box holding every sampled rectangle.
    Scenario,
}

impl Method {
    /// All five, in the order of Table I.
    pub const ALL: [Method; 5] = [
        Method::Mta,
        Method::Mra,
        Method::Cvar,
        Method::Cvarr,
        Method::Scenario,
    ];

    /// The paper's name (`MTA`, `MRA`, `CVaR`, `CVaRR`, `Scenario`), also the key of the scene
    /// file's `paper_table_1`.
    pub fn paper_name(self) -> &'static str {
        match self {
            Method::Mta => "MTA",
            Method::Mra => "MRA",
            Method::Cvar => "CVaR",
            Method::Cvarr => "CVaRR",
            Method::Scenario => "Scenario",
        }
    }

    /// Chance or CVaR (`None` for the scenario approach, which has no risk level).
    pub fn kind(self) -> Option<RiskKind> {
        match self {
            Method::Mta | Method::Mra => Some(RiskKind::Chance),
            Method::Cvar | Method::Cvarr => Some(RiskKind::Cvar),
            Method::Scenario => None,
        }
    }

    /// Whether the moments are robustified (MRA, CVaRR).
    pub fn is_robust(self) -> bool {
        matches!(self, Method::Mra | Method::Cvarr)
    }
}

/// Where `q(x_t) = [p; 1]` lives, i.e. the coordinates the face moments are estimated in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QFrame {
    /// [`QFrame::Start`] for the one-dimensional mean bound, [`QFrame::World`] for the
    /// n-dimensional one (as the paper used it).
    #[default]
    Auto,
    /// World axes centred at the ego's start (SPEC "Numerics"): exactly equivalent to world
    /// coordinates for everything but the n-dimensional mean bound, and well scaled.
    Start,
    /// World coordinates (about 1e3 m from the origin in scene 1).
    World,
    /// The ego frame (rotated and centred at the start).
    Ego,
}

/// Settings of a planner ([`PlannerBuilder::options`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlannerOptions {
    /// Pool all modes of a vehicle into one mode before estimating (the paper's unimodal
    /// variant). Default false.
    pub unimodal: bool,
    /// The mean bound of the robust planners (MRA, CVaRR); ignored by the others. Default
    /// [`MeanBound::OneDim`].
    #[serde(with = "mean_bound_serde")]
    pub mean_bound: MeanBound,
    /// How faces are built from sampled poses. Default [`FaceConvention::Authors`], the
    /// convention of the scene file's `faces` field, which made the paper's Table I. The
    /// scenario box is always built from true footprints (as the authors' code builds it).
    pub faces: FaceConvention,
    /// The coordinates of `q`. Default [`QFrame::Auto`].
    pub frame: QFrame,
    /// A Big-M for every row, used as given (`BigM::User`), instead of the default per-row
    /// smaller of the derived M and the scene's (`BigM::Tightest(scene.risk.big_m)`). For
    /// checking the derived constants. Default None.
    #[serde(default)]
    pub user_big_m: Option<f64>,
    /// How the avoidance disjunctions are written (`big-m`, the paper's, or `hull`).
    /// Default [`Disjunction::BigM`]: it reproduces Table I, and the convex hull pays mainly
    /// with root strengthening in branch and bound (README, speed section).
    #[serde(default, with = "disjunction_serde")]
    pub disjunction: Disjunction,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        Self {
            unimodal: false,
            mean_bound: MeanBound::OneDim,
            faces: FaceConvention::Authors,
            frame: QFrame::Auto,
            user_big_m: None,
            disjunction: Disjunction::BigM,
        }
    }
}

mod disjunction_serde {
    use riskcone_dsl::Disjunction;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(d: &Disjunction, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(d.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Disjunction, D::Error> {
        super::parse_disjunction(&String::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}

/// `big-m` or `hull` (what `--disjunction` takes) as a [`Disjunction`].
///
/// Errors: any other text, with the accepted ones.
pub fn parse_disjunction(text: &str) -> Result<Disjunction, String> {
    match text {
        "big-m" => Ok(Disjunction::BigM),
        "hull" => Ok(Disjunction::Hull),
        other => Err(format!("disjunction '{other}': expected 'big-m' or 'hull'")),
    }
}

mod mean_bound_serde {
    use riskcone_dsl::risk::MeanBound;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(m: &MeanBound, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(super::mean_bound_name(*m))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<MeanBound, D::Error> {
        match String::deserialize(d)?.as_str() {
            "1d" => Ok(MeanBound::OneDim),
            "nd" => Ok(MeanBound::NDim),
            other => Err(serde::de::Error::custom(format!(
                "mean bound '{other}': expected '1d' or 'nd'"
            ))),
        }
    }
}

/// `1d` or `nd`, as the command line spells them.
pub fn mean_bound_name(m: MeanBound) -> &'static str {
    match m {
        MeanBound::OneDim => "1d",
        MeanBound::NDim => "nd",
    }
}

/// `authors` or `footprint`, as the command line spells them.
pub fn faces_name(f: FaceConvention) -> &'static str {
    match f {
        FaceConvention::Authors => "authors",
        FaceConvention::Footprint => "footprint",
    }
}

impl PlannerOptions {
    /// The frame actually used: [`QFrame::Auto`] resolved by the mean bound (world coordinates
    /// for the n-dimensional bound of a robust method, start-centred otherwise).
    pub fn resolved_frame(&self, method: Method) -> QFrame {
        match self.frame {
            QFrame::Auto if method.is_robust() && self.mean_bound == MeanBound::NDim => {
                QFrame::World
            }
            QFrame::Auto => QFrame::Start,
            f => f,
        }
    }
}

/// A compiled planner: the model, the ego trajectory's handles, the program and its size.
#[derive(Debug, Clone)]
pub struct Planner {
    /// Which planner.
    pub method: Method,
    /// Its options.
    pub options: PlannerOptions,
    /// The model as built.
    pub model: Model,
    /// Handles of the ego states (ego frame) and inputs.
    pub trajectory: Trajectory,
    /// The compiled program (Big-M derived from LP bounds, capped by the scene's M).
    pub program: ConeProgram,
    /// The joint avoidance statement of the model (`None` for a scene without other vehicles,
    /// which has nothing to avoid).
    pub avoid: Option<StatementId>,
    /// The compilation the program came from (its facts let a reallocation or the elastic
    /// variant skip the bounds and moments).
    pub compilation: Arc<Compilation>,
    /// Seconds spent building and compiling.
    pub compile_time_s: f64,
    /// Binary variables of the program.
    pub binaries: usize,
    /// Rows of the program.
    pub rows: usize,
    /// The ego frame (`world = rot * p + p0`), to map the plan to the world.
    pub ego_frame: Frame,
    /// Risk events (obstacle, step pairs) of the joint statement.
    pub events: usize,
}

impl Planner {
    /// The same planner keeping only plans of cost at most `u` (the planners minimise their
    /// cost; [`Model::add_objective_cutoff`]), compiled with the LP bounds of `cache`.
    ///
    /// Given a plan known to cost `u` (a completed warm start), every optimal plan survives,
    /// and Big-M and presolve work over the smaller set of states such plans reach: the
    /// constants are smaller, and the avoidance groups of obstacles that no such plan comes
    /// near are dropped with their binaries. The events are not estimated again. Without a
    /// plan of cost `u` the program may be infeasible.
    ///
    /// ```
    /// use riskcone::planners::{Method, Planner, PlannerCache};
    /// use riskcone::scene::synthetic;
    /// let scene = synthetic::generate(0, &Default::default()).unwrap();
    /// let planner = Planner::builder(&scene, Method::Mta).build().unwrap();
    /// // A plan of cost -10 is known (the optimum is -11.01): 27 binaries remain of 46.
    /// let cut = planner.with_cutoff(-10.0, &PlannerCache::new()).unwrap();
    /// assert!(cut.binaries < planner.binaries);
    /// ```
    ///
    /// Errors: a non-finite `u`, a compile error.
    pub fn with_cutoff(&self, u: f64, cache: &PlannerCache) -> Result<Planner, PlannerError> {
        let start = Instant::now();
        let mut model = self.model.clone();
        model.add_objective_cutoff(u)?;
        self.compiled(model, cache, start)
    }

    /// The same model compiled with the LP bounds of `cache` (for a planner from
    /// [`PlannerBuilder::interval_big_m`], the program the same builder with LP bounds would
    /// make, without building the model
    /// and its events again).
    ///
    /// Errors: a compile error.
    pub fn with_lp_bounds(&self, cache: &PlannerCache) -> Result<Planner, PlannerError> {
        self.compiled(self.model.clone(), cache, Instant::now())
    }

    /// `model` (this planner's, perhaps with more statements) compiled with `cache`'s bounds.
    fn compiled(
        &self,
        model: Model,
        cache: &PlannerCache,
        start: Instant,
    ) -> Result<Planner, PlannerError> {
        let compilation = Compilation::new(model, &cache.bounds)?;
        Ok(self.with_compilation(compilation, start))
    }

    /// This planner with another compilation of (a variant of) its model.
    fn with_compilation(&self, compilation: Compilation, start: Instant) -> Planner {
        let program = compilation.program().clone();
        Planner {
            method: self.method,
            options: self.options,
            binaries: program.num_binaries(),
            rows: program.m(),
            model: compilation.model().clone(),
            trajectory: self.trajectory.clone(),
            program,
            avoid: self.avoid,
            compilation: Arc::new(compilation),
            compile_time_s: start.elapsed().as_secs_f64(),
            ego_frame: self.ego_frame,
            events: self.events,
        }
    }

    /// The same planner with the joint risk split by `allocation`: only the compiler's passes
    /// from the risk allocation on run again ([`Compilation::reallocate`]); the events, the
    /// proven bounds and the face moments are this planner's.
    ///
    /// Errors: an allocation of the wrong shape or sum (see [`PlannerBuilder::allocation`]).
    pub fn reallocated(&self, allocation: JointAllocation) -> Result<Planner, PlannerError> {
        let start = Instant::now();
        let avoid = self.avoid.ok_or_else(|| {
            PlannerError::Allocation("the planner has no avoidance statement to reallocate".into())
        })?;
        let compilation = self.compilation.reallocate(avoid, allocation)?;
        Ok(self.with_compilation(compilation, start))
    }
}

/// The frame of `q`'s coordinates: local point `p_q = frame.to_local(p_world)`.
pub(crate) fn q_frame(scene: &Scene, frame: QFrame) -> Frame {
    match frame {
        QFrame::World => Frame::identity(),
        QFrame::Ego => scene.ego_frame(),
        QFrame::Auto | QFrame::Start => scene.start_frame(),
    }
}

/// What a receding-horizon loop keeps from one planner build to the next, so that the next
/// build redoes only what changed.
///
/// - `bounds`: the dual certificates of the Big-M LP bounds ([`ReusedLpBounds`]). Between steps
///   of the same horizon only the initial state moves, which is `b` of those LPs, so every
///   bound is proven by weak duality from the last step's duals, without a solve.
/// - `events`: the faces and moments of the last build's (obstacle, step) events, keyed by
///   their samples ([`obstacles::EventCache`]): recorded predictions are estimated once.
///
/// Both give the same guarantees as a fresh build: the moments are bit for bit the same, and
/// the Big-M constants are valid (at worst a little looser than freshly solved ones).
#[derive(Debug, Default)]
pub struct PlannerCache {
    /// Dual certificates of the LP bounds.
    pub bounds: ReusedLpBounds,
    /// Faces and moments of the last build.
    pub events: obstacles::EventCache,
}

impl PlannerCache {
    /// An empty cache (the first build with it is a fresh one).
    pub fn new() -> Self {
        Self::default()
    }
}

/// How to build a [`Planner`]: the one entry point, [`Planner::builder`], then the settings
/// that differ from the defaults, then [`build`](PlannerBuilder::build).
///
/// The model: ego double integrator from the scene in the ego frame, the authors' diamond
/// limits on velocity and input, objective `py_T^2 + vx_T^2 + vy_T^2 - px_T`, and one joint
/// avoidance statement over every (obstacle, step) event with `eps = scene.risk.epsilon`
/// (split uniformly, `eps / (T J)`, unless [`allocation`](PlannerBuilder::allocation) says
/// otherwise). The scenario planner uses deterministic boxes instead. Big-M comes from LP
/// bounds (`BigM::Tightest(scene.risk.big_m)`: per row the smaller of the derived M and the
/// scene's) unless [`interval_big_m`](PlannerBuilder::interval_big_m) is asked for.
///
/// | setting | default |
/// |---|---|
/// | [`options`](PlannerBuilder::options) | [`PlannerOptions::default`] |
/// | [`x0`](PlannerBuilder::x0) | the scene's start, `(0, 0, v0, 0)` ([`ego::initial_state`]) |
/// | [`allocation`](PlannerBuilder::allocation) | [`JointAllocation::Uniform`] |
/// | [`cache`](PlannerBuilder::cache) | none: every LP solved, every moment estimated |
/// | [`interval_big_m`](PlannerBuilder::interval_big_m) | off: Big-M from LP bounds |
///
/// ```
/// use riskcone::planners::{ego, Method, Planner, PlannerCache, PlannerOptions};
/// use riskcone::scene::synthetic;
/// let scene = synthetic::generate(0, &Default::default()).unwrap();
/// // The paper's planner, every setting at its default.
/// let planner = Planner::builder(&scene, Method::Mta).build().unwrap();
/// assert_eq!(planner.events, scene.obstacles.len() * scene.horizon);
/// // A receding-horizon step: another start, reusing the last build's work.
/// let cache = PlannerCache::new();
/// let x0 = ego::initial_state(&scene);
/// let x1 = [x0[0] + 0.5 * x0[2], x0[1], x0[2], x0[3]];
/// for x in [x0, x1] {
///     Planner::builder(&scene, Method::Mta)
///         .options(&PlannerOptions::default())
///         .x0(x)
///         .cache(&cache)
///         .build()
///         .unwrap();
/// }
/// // The second build estimated no moment again and matched the first's LP structure.
/// assert_eq!(cache.events.last().estimated, 0);
/// assert_eq!(cache.bounds.stats().matched_compiles, 1);
/// ```
#[derive(Clone, Debug)]
pub struct PlannerBuilder<'a> {
    scene: &'a Scene,
    method: Method,
    options: PlannerOptions,
    x0: Option<[f64; 4]>,
    allocation: JointAllocation,
    cache: Option<&'a PlannerCache>,
    interval_bounds: bool,
}

impl Planner {
    /// The builder of `method` on `scene`, every setting at its default (see
    /// [`PlannerBuilder`]).
    pub fn builder(scene: &Scene, method: Method) -> PlannerBuilder<'_> {
        PlannerBuilder {
            scene,
            method,
            options: PlannerOptions::default(),
            x0: None,
            allocation: JointAllocation::Uniform,
            cache: None,
            interval_bounds: false,
        }
    }
}

impl<'a> PlannerBuilder<'a> {
    /// The planner's options.
    pub fn options(mut self, options: &PlannerOptions) -> Self {
        self.options = *options;
        self
    }

    /// Start from the ego-frame state `x0 = (px, py, vx, vy)` instead of `(0, 0, v0, 0)`
    /// (receding-horizon planning); the ego frame stays the scene's.
    pub fn x0(mut self, x0: [f64; 4]) -> Self {
        self.x0 = Some(x0);
        self
    }

    /// Split the joint risk `eps = scene.risk.epsilon` by `allocation` instead of uniformly.
    /// Events are ordered obstacle by obstacle, steps `1..=T` within an obstacle (event
    /// `e = j T + t - 1`), modes as in the scene (one mode when `unimodal`); a
    /// [`JointAllocation::PerEventMode`] must satisfy `sum_e sum_k pi_{e,k} eps_{e,k} = eps`
    /// with every `eps_{e,k}` in (0, 0.5) (checked by the model, an error of
    /// [`build`](PlannerBuilder::build)).
    ///
    /// ```no_run
    /// use riskcone::planners::{Method, Planner};
    /// use riskcone::scene::synthetic;
    /// use riskcone_dsl::risk::JointAllocation;
    /// let scene = synthetic::generate(0, &Default::default()).unwrap();
    /// // Twice the risk to the first event, the rest shared by the others.
    /// let n = scene.obstacles.len() * scene.horizon;
    /// let eps = scene.risk.epsilon;
    /// let first = 2.0 * eps / (n as f64 + 1.0);
    /// let mut per_event = vec![(eps - first) / (n as f64 - 1.0); n];
    /// per_event[0] = first;
    /// let planner = Planner::builder(&scene, Method::Mta)
    ///     .allocation(JointAllocation::PerEvent(per_event))
    ///     .build()
    ///     .unwrap();
    /// assert_eq!(planner.events, n);
    /// ```
    pub fn allocation(mut self, allocation: JointAllocation) -> Self {
        self.allocation = allocation;
        self
    }

    /// Reuse what `cache` holds from the previous build (see [`PlannerCache`]), and keep this
    /// build's pieces in it.
    pub fn cache(mut self, cache: &'a PlannerCache) -> Self {
        self.cache = Some(cache);
        self
    }

    /// Big-M from interval propagation
    /// ([`IntervalBounds`]) instead of
    /// LP bounds: no LP is solved, and the constants are valid but looser, so the relaxation is
    /// weaker. For work where only the integer-fixed program matters (completing a warm start
    /// into a plan: with every binary fixed, any valid Big-M gives the same feasible set), not
    /// for a full branch and bound.
    pub fn interval_big_m(mut self) -> Self {
        self.interval_bounds = true;
        self
    }

    /// Builds the model and compiles it.
    ///
    /// Errors: an inconsistent scene, dynamics that are not 4 states and 2 inputs, too few
    /// samples in a mode to estimate moments, an allocation of the wrong shape or sum, a model
    /// or compile error.
    pub fn build(self) -> Result<Planner, PlannerError> {
        let PlannerBuilder {
            scene,
            method,
            options,
            x0,
            allocation,
            cache,
            interval_bounds,
        } = self;
        let options = &options;
        let x0 = x0.unwrap_or_else(|| ego::initial_state(scene));
        let x0 = &x0;
        let start = Instant::now();
        scene.validate()?;
        let mut model = Model::new();
        let trajectory = ego::add_ego_from(&mut model, scene, x0)?;
        let frame_kind = options.resolved_frame(method);
        let frame = q_frame(scene, frame_kind);
        let ego_frame = scene.ego_frame();
        // q(x_t) = [p_q; 1] with p_q the ego position in the q frame: p_world = R_e p_ego + o_e,
        // p_q = R_q^T (p_world - o_q), affine in the state.
        let to_q = frame.rotation.transpose() * ego_frame.rotation;
        let offset: Vector2<f64> = frame.rotation.transpose() * (ego_frame.origin - frame.origin);
        let q_of = |t: usize| -> riskcone_dsl::VecExpr {
            let x = trajectory.x(t);
            let px = &x[0];
            let py = &x[1];
            vec![
                to_q[(0, 0)] * px + to_q[(0, 1)] * py + offset.x,
                to_q[(1, 0)] * px + to_q[(1, 1)] * py + offset.y,
                1.0.into(),
            ]
            .into()
        };
        let events = obstacles::events_cached(
            scene,
            method,
            options,
            &frame,
            q_of,
            cache.map(|c| &c.events),
        )?;
        let n_events = events.len();
        let eps = scene.risk.epsilon;
        let spec = avoid_spec(scene, method, options, eps)?.allocation(allocation);
        // A scene without other vehicles has nothing to avoid: no risk statement, and the plan
        // is the optimum of the dynamics, limits and objective alone.
        let avoid = if events.is_empty() {
            None
        } else {
            Some(model.add_avoid(&format!("avoid ({})", method.paper_name()), events, spec)?)
        };
        model.set_compile_options(CompileOptions {
            disjunction: options.disjunction,
            ..CompileOptions::default()
        });
        // Without a cache, the LP bounds come from a dense simplex with dual certificates
        // (SimplexBounds): the constants of LpBounds to solver accuracy, without a conic
        // solve (about 0.8 ms against 8-15 ms on scene 1). The bounds pay for themselves:
        // interval bounds leave 46 binaries instead of 18 on MTA and cost 40 nodes instead of
        // 26 (190 ms instead of 77 ms of solve).
        let bounds: &dyn BoundOracleFactory = match cache {
            _ if interval_bounds => &IntervalBounds,
            Some(c) => &c.bounds,
            None => &SimplexBounds,
        };
        let compilation = Compilation::new(model, bounds)?;
        let program = compilation.program().clone();
        Ok(Planner {
            method,
            options: *options,
            binaries: program.num_binaries(),
            rows: program.m(),
            model: compilation.model().clone(),
            trajectory,
            program,
            avoid,
            compilation: Arc::new(compilation),
            compile_time_s: start.elapsed().as_secs_f64(),
            ego_frame,
            events: n_events,
        })
    }
}

/// The planner's joint avoidance spec: kind and moments of `method`, total risk `eps` split
/// uniformly, Big-M per row the smaller of the derived M and the scene's (or the user's M).
fn avoid_spec(
    scene: &Scene,
    method: Method,
    options: &PlannerOptions,
    eps: f64,
) -> Result<AvoidSpec, PlannerError> {
    let base = match method.kind() {
        Some(RiskKind::Cvar) => AvoidSpec::cvar(eps),
        // Deterministic faces (scenario): the cone term vanishes whatever Gamma is.
        Some(RiskKind::Chance) | None => AvoidSpec::chance(eps),
    };
    let moments = if method.is_robust() {
        Moments::Robust {
            beta: MomentBeta::split(scene.risk.beta)?,
            mean_bound: options.mean_bound,
        }
    } else {
        Moments::Trusted
    };
    Ok(base.moments(moments).big_m(
        options
            .user_big_m
            .map_or(BigM::Tightest(scene.risk.big_m), BigM::User),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::synthetic::{generate, SyntheticOptions};
    use riskcone_backends::{BranchAndBound, SolveOptions, Solver, Status};

    fn small_scene() -> Scene {
        let opts = SyntheticOptions {
            vehicles: 2,
            horizon: 5,
            samples_per_vehicle: 300,
            ..SyntheticOptions::default()
        };
        generate(1, &opts).unwrap()
    }

    fn optimum(p: &ConeProgram) -> (Status, Option<f64>) {
        let opts = SolveOptions {
            rel_gap: 1e-7,
            ..SolveOptions::default()
        };
        let sol = BranchAndBound::new().solve(p, &opts).unwrap();
        (sol.status, sol.objective)
    }

    #[test]
    fn a_cutoff_above_the_optimum_keeps_it_and_one_below_leaves_no_plan() {
        let scene = small_scene();
        let planner = Planner::builder(&scene, Method::Mta).build().unwrap();
        // The reference: the planner without a cutoff.
        let (status, best) = optimum(&planner.program);
        assert_eq!(status, Status::Optimal);
        let best = best.unwrap();
        let cache = PlannerCache::new();
        let slack = 0.05 * (1.0 + best.abs());
        let above = planner.with_cutoff(best + slack, &cache).unwrap();
        let (status, cut) = optimum(&above.program);
        assert_eq!(status, Status::Optimal);
        assert!((cut.unwrap() - best).abs() <= 1e-5 * (1.0 + best.abs()));
        assert!(above.binaries <= planner.binaries);
        assert_eq!(
            above.program.n - above.binaries,
            planner.program.n - planner.binaries
        );
        let below = planner.with_cutoff(best - slack, &cache).unwrap();
        assert_eq!(optimum(&below.program).0, Status::Infeasible);
        assert!(planner.with_cutoff(f64::NAN, &cache).is_err());
    }

    #[test]
    fn a_quick_build_compiled_with_lp_bounds_is_the_cached_build() {
        let scene = small_scene();
        let opts = PlannerOptions::default();
        let x0 = ego::initial_state(&scene);
        let quick = Planner::builder(&scene, Method::Mta)
            .options(&opts)
            .x0(x0)
            .cache(&PlannerCache::new())
            .interval_big_m()
            .build()
            .unwrap();
        let recompiled = quick.with_lp_bounds(&PlannerCache::new()).unwrap();
        // The reference: the same step built from scratch through the LP bounds.
        let cached = Planner::builder(&scene, Method::Mta)
            .options(&opts)
            .x0(x0)
            .cache(&PlannerCache::new())
            .build()
            .unwrap();
        assert_eq!(recompiled.program, cached.program);
        assert!(recompiled.binaries <= quick.binaries);
    }

    #[test]
    fn a_cached_build_from_a_moved_state_has_the_fresh_builds_optimum() {
        let scene = small_scene();
        let opts = PlannerOptions::default();
        let cache = PlannerCache::new();
        let x0 = ego::initial_state(&scene);
        let _ = Planner::builder(&scene, Method::Mta)
            .options(&opts)
            .x0(x0)
            .cache(&cache)
            .build()
            .unwrap();
        let solved = cache.bounds.stats().solved;
        // The ego a step on (inside both diamonds: |uy| <= 0.77 ux, |vy| <= 0.5 vx).
        let x1 = crate::mpc::warm::next_state(&scene, &x0, &[2.0, 0.5]).unwrap();
        let warm = Planner::builder(&scene, Method::Mta)
            .options(&opts)
            .x0(x1)
            .cache(&cache)
            .build()
            .unwrap();
        let stats = cache.bounds.stats();
        assert_eq!(stats.solved, solved, "every bound from a certificate");
        assert!(stats.reused > 0);
        assert_eq!(cache.events.last().estimated, 0);
        // The reference: a fresh build at x1 (every LP solved, every moment estimated).
        let fresh = Planner::builder(&scene, Method::Mta)
            .options(&opts)
            .x0(x1)
            .build()
            .unwrap();
        let (ws, w) = optimum(&warm.program);
        let (fs, f) = optimum(&fresh.program);
        assert_eq!((ws, fs), (Status::Optimal, Status::Optimal));
        let (w, f) = (w.unwrap(), f.unwrap());
        assert!((w - f).abs() <= 1e-5 * (1.0 + f.abs()), "{w} vs {f}");
    }

    #[test]
    fn frame_resolution() {
        let nd = PlannerOptions {
            mean_bound: MeanBound::NDim,
            ..Default::default()
        };
        assert_eq!(nd.resolved_frame(Method::Mra), QFrame::World);
        assert_eq!(nd.resolved_frame(Method::Mta), QFrame::Start);
        assert_eq!(
            PlannerOptions::default().resolved_frame(Method::Cvarr),
            QFrame::Start
        );
        let ego = PlannerOptions {
            frame: QFrame::Ego,
            ..nd
        };
        assert_eq!(ego.resolved_frame(Method::Mra), QFrame::Ego);
    }
}
