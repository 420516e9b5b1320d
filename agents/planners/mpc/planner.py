"""``predictive-mpc``: sampling-based model-predictive control (MPPI) over the forecasts.

Every step the policy optimises a 12-step sequence of commands (forward speed [m/s] and
turn rate [rad/s]; holonomic: robot-frame velocity [m/s]) over the forecast horizon
(12 × ``dt``), executes its first command and keeps the rest, shifted by one step, as the
next step's starting guess (warm start). One step is ``iterations`` rounds of MPPI
(Williams et al.): ``n_samples`` sequences are drawn around the current guess with
temporally smoothed Gaussian noise, clipped to the robot's command box, rolled out with
the env's own dynamics (:func:`envs.robot.unicycle_sequence_rollout` /
:func:`~envs.robot.holonomic_sequence_rollout`: acceleration limits included) and the
guess becomes their average weighted by ``exp(-(J - min J) / temperature)``. Three
deterministic sequences join the samples every round: the current guess, braking to a
stop, and a constant command along the cost-to-go descent. The executed sequence is the
weighted average unless the best single sample costs less (averages of "pass left" and
"pass right" can pass through a person).

Cost of a rolled-out sequence with positions p_t (t = 1..12)::

    J =  w_goal      · mean_t g_t / (v_max · dt)           g_t: cost-to-go [m] (running minimum,
                                                            0 once within the goal radius)
       + w_static    · mean_t max(0, m_s − s_t)² / m_s²     s_t: static clearance − robot radius
       + w_collision · Σ_t [s_t < static_contact]
       + w_people    · Σ_t γ^t Σ_j max(0, m_p − d_jt)² / m_p²
       + w_collision · Σ_t κ^t [min_j d_jt < 0]
       + w_turn · mean_t (ω_t / ω_max)²  + w_reverse · mean_t max(0, −v_t) / v_rev
       + w_smooth · mean_t ‖Δu_t / Δu_max‖²

with d_jt = |p_t − q_jt| − (r_robot + r_person + ε_0 + ε_v · t · dt): the surface
clearance to person j's forecast position q_jt at the matching step, inflated with the
horizon (forecast uncertainty). People without a forecast are held at their current
position (predictor ``none``: the no-prediction baseline); people who vanish from the
observation (tracking dropouts) are kept for ``memory_steps`` decisions along their last
forecast (:mod:`agents.planners.mpc.memory`). g and s come from the layout's
fields (:mod:`thor_sim.world.fields`): the robot knows its map and its world pose
(observation entry ``pose``).

Why MPPI rather than CEM: with a warm start one weighted update per step is already close
to converged, and the soft-min average gives smooth commands without sorting elites; two
rounds of 32 samples (the three deterministic sequences are costed once: 68 rolled-out
sequences) were sized for a 2 ms decision budget (``benchmarks/bench_mpc.py``). A whole
decision, from the observation to the action, runs in one compiled call
(:mod:`agents.planners.mpc.observed_decision`, about 0.1 ms; the sampling noise of an
episode's decisions is drawn once per process, :mod:`agents.planners.mpc.noise`);
:meth:`PredictiveMPC.act_reference` takes the same steps one call at a time, and the
decision's numpy formulation (:func:`agents.planners.mpc.numpy_reference.plan_numpy` with the batch cost of
:class:`agents.planners.mpc.cost.SequenceCost`) is the reference it is tested against, and is
about eight times slower (numpy's per-call overhead on small arrays). The planner runs at
every env step of the default training recipe (:mod:`agents.models.planner_entry`), so its cost is
training throughput.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from agents.planners.mpc import records
from agents.planners.mpc.cost import T_STEPS, SequenceCost
from agents.planners.mpc.kernels import guide as guide_command
from agents.planners.mpc.kernels import observed_people
from agents.planners.mpc.kernels_reference import decide
from agents.planners.mpc.memory import TrackMemory
from agents.planners.mpc.noise import noise_stream
from agents.planners.mpc.observed_decision import act as act_compiled
from agents.planners.mpc.params import COST_PARAMETERS, check_parameters
from agents.planners.mpc.records import DecisionInputs
from agents.protocol import RobotLimits
from envs.config import EnvConfig
from thor_sim.world.fields import PlanningFields, planning_fields
from thor_sim.world.layout import Layout


@dataclass
class _State:
    """What the policy carries from one step to the next (one episode)."""

    memory: TrackMemory
    draws: int = 0  # decisions whose sampling noise was taken (agents.planners.mpc.noise)
    noise_rng: dict[str, Any] = field(default_factory=dict)  # past the cached noise
    guess: np.ndarray | None = None  # (T, 2) command sequence
    fields: PlanningFields | None = None
    field_terms: tuple[Any, ...] | None = None  # (fields, what the compiled decision reads)
    goal: np.ndarray | None = None  # (2,) world goal the fields were built for
    planned_path: np.ndarray | None = None  # (T, 2) world frame
    path_terms: tuple[Any, ...] | None = None  # (x, y, cos, sin, path): planned_path, lazily
    plan: np.ndarray | None = None  # (T, 2) the last executed command sequence
    warm_started: bool = False  # the last decision started from the previous solution
    steps: int = 0


@dataclass(frozen=True, eq=False)
class PredictiveMPC:
    """``predictive-mpc``; see the module docstring for the algorithm and cost.

    Attributes:
        limits: the robot.
        layout: the map the robot knows (its distance and cost-to-go fields).
        n_samples: sampled sequences per round (besides the three deterministic ones).
        iterations: MPPI rounds per decision.
        temperature: λ of the MPPI weights (cost units).
        noise_speed [m/s], noise_turn [rad/s]: noise standard deviations (holonomic: both
            axes use ``noise_speed``); ``noise_smoothing`` (0..1) the noise's per-step
            correlation.
        w_goal, w_static, w_people, w_collision, w_turn, w_reverse, w_smooth: cost weights.
        static_margin, people_margin: desired clearances [m] (robot edge to shelf, and
            robot edge to inflated person).
        static_contact: static clearance [m] below which a step counts as a contact (the
            interpolated field may overestimate the clearance near corners by ~3 cm).
        people_inflation [m], people_growth [m/s]: ε_0 and ε_v of the person radius.
        discount, collision_discount: γ and κ.
        memory_steps: decisions a person who vanished from the observation is kept,
            along the last forecast (:mod:`agents.planners.mpc.memory`; 0: forgotten at once);
            ``memory_gate`` [m]: a present person this close to where a remembered one
            was forecast is that person.
        seed: the sampling seed; the generator restarts at every episode start.
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    layout: Layout | None = None
    n_samples: int = 32
    iterations: int = 2
    temperature: float = 0.3
    noise_speed: float = 0.25
    noise_turn: float = 0.5
    noise_smoothing: float = 0.6
    w_goal: float = 1.0
    w_static: float = 4.0
    w_people: float = 2.0
    w_collision: float = 30.0
    w_turn: float = 0.05
    w_reverse: float = 0.3
    w_smooth: float = 0.1
    static_margin: float = 0.3
    static_contact: float = 0.05
    people_margin: float = 0.5
    people_inflation: float = 0.05
    people_growth: float = 0.08
    discount: float = 0.95
    collision_discount: float = 0.85
    memory_steps: int = 5
    memory_gate: float = 0.8
    seed: int = 0
    _state: _State = field(init=False, repr=False)
    _smoother: np.ndarray = field(init=False, repr=False)
    _cost: SequenceCost = field(init=False, repr=False)
    ENV_FIELDS: ClassVar[frozenset[str]] = frozenset({"limits"})
    """Fields :meth:`from_env` takes from the env config (not policy parameters)."""

    @classmethod
    def from_env(
        cls, config: EnvConfig, layout: Layout | str | Path | None = None, **params: Any
    ) -> PredictiveMPC:
        """The MPC for the env ``config``: its robot limits, and ``layout`` (a Layout, a
        layout file, or None: the env's own layout for ``config``, as the env builds it)."""
        from envs.sources import get_layout

        if layout is None:
            layout = get_layout(config.layout, config.data)
        elif isinstance(layout, str | Path):
            layout = get_layout(str(layout), config.data)
        return cls(limits=RobotLimits.from_env_config(config), layout=layout, **params)

    def __post_init__(self) -> None:
        check_parameters(self)
        # AR(1) smoothing of white noise as one (T, T) matrix, rows scaled to unit variance
        a = self.noise_smoothing
        k = np.arange(T_STEPS)
        lag = k[:, None] - k[None, :]
        m = np.where(lag >= 0, (1 - a) * a ** np.maximum(lag, 0), 0.0)
        m /= np.sqrt((m**2).sum(axis=1, keepdims=True))
        object.__setattr__(self, "_smoother", m)
        object.__setattr__(self, "_state", self._new_state())
        lim = self.limits
        dt = lim.dt
        if lim.robot_model == "holonomic":
            hi = np.array([lim.max_speed, lim.max_speed])
            lo = -hi
            du = np.full(2, lim.max_acceleration * dt)
            sigma = np.array([self.noise_speed, self.noise_speed])
        else:
            lo = np.array([-lim.max_reverse_speed, -lim.max_turn_rate])
            hi = np.array([lim.max_speed, lim.max_turn_rate])
            du = np.array([lim.max_acceleration, lim.max_angular_acceleration]) * dt
            sigma = np.array([self.noise_speed, self.noise_turn])
        du = np.maximum(du, 1e-9)
        pre = {
            "_lo": lo.reshape(2, 1),
            "_hi": hi.reshape(2, 1),
            "_du": du.reshape(2, 1),
            # the smoothing and the noise scales as one (2T, 2T) matrix on (step, axis)
            # rows: noise (T, 2, N) = this @ white (2T, N)
            "_noise": np.kron(m, np.diag(sigma)),
            # how far each step can have moved towards a target, (T, 2, 1)
            "_reach": (du * np.arange(1, T_STEPS + 1)[:, None])[:, :, None],
        }
        for name, value in pre.items():
            object.__setattr__(self, name, value)
        cost = SequenceCost(
            limits=lim,
            du=self._du.ravel(),
            **{name: getattr(self, name) for name in COST_PARAMETERS},
        )
        object.__setattr__(self, "_cost", cost)
        config = records.config_record(
            dt=dt,
            goal_radius=lim.goal_radius,
            inv_temperature=1.0 / self.temperature,
            static_short=cost.static_short,
            static_contact=cost.static_contact_radius,
            lo_0=lo[0],
            lo_1=lo[1],
            hi_0=hi[0],
            hi_1=hi[1],
            du_0=du[0],
            du_1=du[1],
            holonomic=lim.robot_model == "holonomic",
        )
        object.__setattr__(self, "_config", config)
        object.__setattr__(self, "_no_guess", np.zeros((T_STEPS, 2)))
        object.__setattr__(self, "_no_tracks", np.zeros((0, T_STEPS), dtype=np.complex128))
        constants = (
            self.memory_steps,
            float(self.memory_gate),
            self.n_samples,
            self.iterations,
            float(lim.max_speed),
            float(lim.max_reverse_speed),
            float(lim.max_turn_rate),
        )
        object.__setattr__(self, "_constants", constants)  # of the compiled decision
        stream = noise_stream(self.seed, self.iterations * self.n_samples, self._noise)
        object.__setattr__(self, "_stream", stream)
        object.__setattr__(self, "_plain", False)  # True: act_reference (tests)

    # ------------------------------------------------------------------ public state
    @property
    def planned_path(self) -> np.ndarray | None:
        """(T, 2) world-frame [m] positions of the executed plan (after each predict)."""
        st = self._state
        if st.path_terms is not None:  # left by the compiled decision: made when read
            px, py, c, s, path = st.path_terms
            world = complex(px, py) + complex(c, s) * path  # numpy's complex product
            st.planned_path, st.path_terms = world.view(np.float64).reshape(T_STEPS, 2), None
        return st.planned_path

    @property
    def warm_started(self) -> bool:
        """True when the last decision started from the previous step's shifted solution."""
        return self._state.warm_started

    @property
    def commands(self) -> np.ndarray | None:
        """(T, 2) the executed plan's commands (speed [m/s], turn rate [rad/s]; holonomic:
        robot-frame velocity [m/s]) of the last decision."""
        return self._state.plan

    @property
    def warm_start(self) -> np.ndarray | None:
        """(T, 2) the commands the next decision starts from (the plan shifted by a step)."""
        return self._state.guess

    def reset(self) -> None:
        """Forget the episode: no warm start, no remembered people, the sampling noise
        restarts at ``seed``'s first draw."""
        object.__setattr__(self, "_state", self._new_state())

    def prepare(self, goal: np.ndarray) -> None:
        """Build ahead the fields of an episode to ``goal`` (2,) [m], e.g. while a
        vectorised env waits for actions: :func:`~thor_sim.world.fields.planning_fields` is
        cached per goal cell, so that episode's first decision finds them. Changes no
        decision."""
        planning_fields(self.layout, np.asarray(goal, dtype=np.float64))

    def _new_state(self) -> _State:
        return _State(TrackMemory(self.memory_steps, self.memory_gate))

    def _next_noise(self) -> np.ndarray:
        """(T, 2, iterations · n_samples) read-only: the episode's next sampling noise, as
        a generator restarted at ``seed`` gives it (:mod:`agents.planners.mpc.noise`)."""
        st = self._state
        st.draws += 1
        return self._stream.noise(st.draws - 1, st.noise_rng)

    # ------------------------------------------------------------------ predict
    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """Action (2,) for one observation ((1, ...)-batched: (1, 2)); ``state`` passes
        through. ``episode_start`` true (or the first call) resets the episode state."""
        robot = observation["robot"]
        batched = np.ndim(robot) == 2
        if batched and len(robot) != 1:
            raise ValueError(
                f"predictive-mpc plans for one env at a time (it keeps a warm start); got a "
                f"batch of {len(robot)} observations: use one policy per env"
            )
        if "pose" not in observation:
            raise ValueError(
                "predictive-mpc needs the observation entry 'pose' (world-frame x, y, heading)"
            )
        if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
            self.reset()
        action = self.act(observation).astype(np.float32)
        return (action[None] if batched else action), state

    def act(self, observation: Any) -> np.ndarray:
        """Normalised action (2,) for one observation (flat or structured entries): one
        compiled call (:mod:`agents.planners.mpc.observed_decision`)."""
        if self._plain:
            return self.act_reference(observation)
        return act_compiled(self, observation)

    def act_reference(self, observation: Any) -> np.ndarray:
        """:meth:`act` one step at a time (:meth:`decision_inputs`, :meth:`plan`): the
        reference the compiled decision equals bit for bit."""
        st = self._state
        inputs = self.decision_inputs(observation)
        plan, path = self.plan(inputs)
        # (T,) complex x + iy viewed as (T, 2) float64 (x, y)
        pose = inputs.pose
        world = complex(pose[0], pose[1]) + complex(math.cos(pose[2]), math.sin(pose[2])) * path
        st.planned_path, st.path_terms = world.view(np.float64).reshape(T_STEPS, 2), None
        st.plan = plan
        st.guess = np.concatenate([plan[1:], plan[-1:]])
        st.warm_started = inputs.guess is not None
        st.steps += 1
        return self._normalised(plan[0])

    def decision_inputs(self, observation: Any) -> DecisionInputs:
        """What one decision plans from (see :class:`DecisionInputs`). Advances the episode
        state: the sampling noise, the track memory and the fields (a new goal)."""
        st, lim = self._state, self.limits
        # plain floats (the same float64 arithmetic as numpy scalars, less overhead)
        rx, ry, rvx, rvy, rw = np.asarray(observation["robot"], dtype=np.float64).ravel().tolist()
        px, py, heading = np.asarray(observation["pose"], dtype=np.float64).ravel().tolist()
        c, s = math.cos(heading), math.sin(heading)
        goal_world = (px + rx * c - ry * s, py + rx * s + ry * c)
        if (
            st.fields is None
            or st.goal is None
            or abs(goal_world[0] - st.goal[0]) > 0.02
            or abs(goal_world[1] - st.goal[1]) > 0.02
        ):
            st.fields = planning_fields(self.layout, np.array(goal_world))
            st.goal = goal_world
        if lim.robot_model == "holonomic":
            u0 = np.array([rvx, rvy])
        else:
            # signed forward speed (the observed velocity is at the mid-step heading)
            u0 = np.array([math.copysign(math.hypot(rvx, rvy), rvx), rw])
        now, future = observed_people(
            np.asarray(observation["people_mask"]).ravel(),
            np.asarray(observation["people_position"]).ravel(),
            np.asarray(observation["forecast"]).ravel(),
            np.asarray(observation["forecast_mask"]).ravel(),
            T_STEPS,
        )
        if self.memory_steps:  # people who vanished: along their last forecast
            now, future = st.memory.update_in_frame(now, future, complex(px, py), complex(c, s))
        # every round's noise at once (the same random numbers as one draw per round)
        noises = self._next_noise().copy()
        guide = guide_command(
            st.fields.field.kernel,
            px,
            py,
            c,
            s,
            lim.max_speed,
            lim.max_turn_rate,
            lim.robot_model == "holonomic",
        )
        return DecisionInputs(
            st.fields, (px, py, heading), u0, st.guess, guide, noises, now, future
        )

    def plan(self, inputs: DecisionInputs) -> tuple[np.ndarray, np.ndarray]:
        """The executed plan (T, 2) and its robot-frame positions (T,) complex [m] of one
        decision (:func:`agents.planners.mpc.kernels_reference.decide`, the plain form of the
        compiled decision)."""
        grid = inputs.fields.field
        inv = 1.0 / grid.resolution
        px, py, heading = inputs.pose
        guess = inputs.guess
        return decide(
            records.Start(
                inputs.u0,
                self._no_guess if guess is None else guess,
                guess is not None,
                inputs.guide,
            ),
            records.Samples(inputs.noises, self.n_samples, self.iterations),
            self._config,
            self._cost.steps,
            grid.kernel,
            records.Frame(
                complex(math.cos(heading), math.sin(heading)) * inv,
                complex(px - float(grid.origin[0]), py - float(grid.origin[1])) * inv,
            ),
            records.People(inputs.now, inputs.future),
        )

    # ------------------------------------------------------------------ pieces
    def _normalised(self, command: np.ndarray) -> np.ndarray:
        """Command (2,) [m/s, rad/s] → the env's normalised action in [-1, 1]²."""
        lim = self.limits
        v, w = command.tolist()
        if lim.robot_model == "holonomic":
            scale = max(lim.max_speed, 1e-9)
            a0, a1 = v / scale, w / scale
        else:
            a0 = v / lim.max_speed if v >= 0 else v / max(lim.max_reverse_speed, 1e-9)
            a1 = w / max(lim.max_turn_rate, 1e-9)
        return np.array([min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)])
