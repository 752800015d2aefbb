"""robosuite tasks for iris-vision: construction, robomimic `env_args`, states and upright frames.

The robosuite environment is built without its own renderer: frames come from a `SceneRenderer`
mirrored from the physics, the same path that renders datasets, so a live frame and a replayed
frame of one state agree.
"""

from __future__ import annotations

import contextlib
import copy
import inspect
import logging
from collections.abc import Collection

import numpy as np

from iris_vision.envs.robosuite_tasks import ROBOSUITE_ENV_TYPE
from iris_vision.render.cameras import with_camera
from iris_vision.render.renderer import RenderSpec, SceneRenderer

log = logging.getLogger(__name__)


def _robosuite_kwargs(env_args: dict) -> dict:
    """env_kwargs as robosuite 1.5 accepts them, whatever robosuite version wrote the file.

    We never let robosuite render (our renderer does), never reset hard, and convert robomimic
    1.4-era part-controller configs to 1.5 composite configs.
    """
    import robosuite
    from robosuite.controllers.composite.composite_controller_factory import refactor_composite_controller_config

    kwargs = copy.deepcopy(env_args.get("env_kwargs", {}))
    robots = kwargs.get("robots", ["Panda"])
    robots = [robots] if isinstance(robots, str) else list(robots)
    kwargs["robots"] = robots
    ctrl = kwargs.get("controller_configs")
    if ctrl is None:
        from robosuite.controllers import load_composite_controller_config

        ctrl = load_composite_controller_config(controller="BASIC", robot=robots[0])
    ctrl = refactor_composite_controller_config(ctrl, robots[0], ["right"])  # no-op on 1.5 configs
    kwargs["controller_configs"] = ctrl
    kwargs.update(
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        hard_reset=False,
        ignore_done=True,
    )
    env_cls = robosuite.environments.base.REGISTERED_ENVS.get(env_args["env_name"])
    if env_cls is None:
        raise ValueError(f"env_args names env {env_args['env_name']!r}, which robosuite {robosuite.__version__} lacks")
    # Subclasses such as PickPlaceCan pass **kwargs up: accept what any class in the chain names.
    accepted = {name for cls in env_cls.__mro__ if "__init__" in vars(cls) for name in inspect.signature(cls.__init__).parameters}
    dropped = sorted(k for k in kwargs if k not in accepted)
    if dropped:
        log.warning("ignoring env_kwargs robosuite %s does not accept: %s", robosuite.__version__, dropped)
    return {k: v for k, v in kwargs.items() if k in accepted}


def _drop_parts_robots_lack(env) -> None:
    """Remove from each robot's composite controller config the body parts it does not have (a single
    arm's BASIC config names left, torso, head, base and legs too). robosuite skips them anyway, but
    it reloads the controllers at every reset and logs five warnings each time, which bury a
    collection's or an evaluation's progress."""
    for robot in env.robots:
        parts = robot.composite_controller_config.get("body_parts", {})
        for name in [name for name in parts if not robot.has_part(name)]:
            del parts[name]


@contextlib.contextmanager
def _seeded_default_rng(seed: int):
    """robosuite draws some model parameters (Lift's cube size, for one) from
    `np.random.default_rng()` with no seed while building the model. Make those draws come from
    `seed`, so that every environment built from the same env_args is the same model."""
    original = np.random.default_rng
    seeds = np.random.SeedSequence(seed)
    np.random.default_rng = lambda s=None: original(seeds.spawn(1)[0] if s is None else s)
    try:
        yield
    finally:
        np.random.default_rng = original


class _CacheReads(dict):
    """A copy of robosuite's observation cache that records which entries a sensor looks up."""

    def __init__(self, cache: dict):
        super().__init__(cache)
        self.read: set[str] = set()

    def __contains__(self, key) -> bool:
        self.read.add(key)
        return super().__contains__(key)

    def __getitem__(self, key):
        self.read.add(key)
        return super().__getitem__(key)


def needed_observables(observables: dict, cache: dict, keys: Collection[str]) -> set[str] | None:
    """The observables that observations `keys` need: those named, those of a named modality's
    concatenation (`object-state`: every `object` observable), and, in turn, those whose cached
    values their sensors read (Lift's gripper_to_cube_pos reads robot0_eef_pos). None (all are
    needed) when a sensor reads a cache entry that no observable names: another sensor writes it."""
    keep = {name for name, o in observables.items() if name in keys or f"{o.modality}-state" in keys}
    todo = list(keep)
    while todo:
        probe = _CacheReads(cache)  # the full cache: a sensor's reads may stop at the first missing entry
        observables[todo.pop()]._sensor(probe)
        if not probe.read <= observables.keys():
            return None
        todo += probe.read - keep
        keep |= probe.read
    return keep


class RobosuiteEnv:
    """A robosuite task with flattened-state access, robomimic-style resets and upright frames."""

    def __init__(self, env_args: dict, render: RenderSpec | None = None, model_seed: int = 0,
                 keys: Collection[str] | None = None):
        """`keys`: the observations the caller reads from reset() and step() (None: all), so that
        robosuite computes only the observables they need; only `keys` are then promised in them
        (others may be absent, or stale where a task's reset turns its own sensors back on)."""
        import robosuite

        if env_args.get("type", ROBOSUITE_ENV_TYPE) != ROBOSUITE_ENV_TYPE:
            raise ValueError(f"env_args type {env_args.get('type')} is not robosuite (type {ROBOSUITE_ENV_TYPE})")
        self.env_args = env_args
        self.render_spec = render
        with _seeded_default_rng(model_seed):
            self.env = robosuite.make(env_args["env_name"], **_robosuite_kwargs(env_args))
        _drop_parts_robots_lack(self.env)
        # Read the XML now: MjModel.get_xml() saves MuJoCo's *last parsed* XML, process-wide, so
        # after any other model is compiled (a render model, say) it would describe that one.
        self._xml = self.env.sim.model.get_xml()
        self._renderer: SceneRenderer | None = None
        self._rendered_model = None  # the MjModel the renderer mirrors; replaced on a model reload
        self._loaded_xml: str | None = None
        self._past_rerenders = 0
        self._past_read_back_s = 0.0
        self._off: list[str] = []  # observables turned off for `keys`, again after each reset
        self.env.reset()
        if keys is not None:
            self._compute_only(keys)

    def _compute_only(self, keys: Collection[str]) -> None:
        # robosuite updates every enabled observable at each physics substep (25 per Lift step) and
        # computes each one once per step, whether or not anyone reads it. A sensor may also write
        # cache entries under other names (robosuite's object-to-eef quaternion is written by the
        # position's sensor), which needed_observables cannot see: so the lean observation is checked
        # against the full one on this state, and everything stays on if any of `keys` differs.
        observables = self.env._observables
        keep = needed_observables(observables, self.env._obs_cache, keys)
        if keep is None:
            return
        full = self.env._get_observations(force_update=True)
        off = [name for name, o in observables.items() if name not in keep and o.is_enabled()]
        self._set_enabled(off, False)
        lean = self.env._get_observations(force_update=True)
        if all(k not in full or (k in lean and np.array_equal(full[k], lean[k])) for k in keys):
            self._off = off
        else:
            self._set_enabled(off, True)

    def _set_enabled(self, names: list[str], enabled: bool) -> None:
        for name in names:
            self.env.modify_observable(name, "enabled", enabled)

    # --- episode control -------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> dict[str, np.ndarray]:
        """A new randomized instance; `seed` makes it reproducible (the env's own generator is reseeded
        in place, since robosuite's placement samplers hold a reference to it)."""
        if seed is not None:
            self.env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
        obs = self.env.reset()
        self._set_enabled(self._off, False)  # a task's reset may enable its sensors again (PickPlace does)
        return obs

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, dict]:
        obs, reward, _, info = self.env.step(action)
        success = self.is_success()
        return obs, float(reward), success, {**info, "success": success}

    def is_success(self) -> bool:
        return bool(self.env._check_success())

    # --- states, robomimic style -----------------------------------------------------------
    def get_state(self) -> np.ndarray:
        return np.asarray(self.env.sim.get_state().flatten(), dtype=np.float64)

    def set_state(self, state: np.ndarray) -> None:
        self.env.sim.set_state_from_flattened(np.asarray(state, dtype=np.float64))
        self.env.sim.forward()

    def model_xml(self) -> str:
        """The loaded model's MJCF (sim.model's, not env.model's: the latter misses the Can task's
        visual target objects), as read right after it was loaded."""
        return self._xml

    def reset_to(self, model_file: str | None, state: np.ndarray) -> None:
        """Load a stored model (if given and different from the loaded one) and set a stored state."""
        if model_file is not None:
            self.load_model(model_file)
        self.set_state(state)

    def load_model(self, model_file: str) -> None:
        """Load a stored model (MJCF XML), unless it is the one loaded."""
        xml = self.env.edit_model_xml(model_file)
        if xml != self._loaded_xml:  # reloading costs ~1 s; consecutive demos often share a model
            self.env.reset_from_xml_string(xml)
            self.env.sim.reset()
            self._loaded_xml = xml
            self._xml = self.env.sim.model.get_xml()

    @property
    def state_dim(self) -> int:
        """Width of a flattened state of the loaded model: [time, qpos, qvel]."""
        return len(self.get_state())

    # --- frames -----------------------------------------------------------------------------
    def render(self) -> np.ndarray:
        """Upright uint8 (size, size, 3) frame of the current state."""
        if self.render_spec is None:
            raise RuntimeError("this environment was built without a RenderSpec; pass render=RenderSpec(...)")
        model = self.env.sim.model._model
        if self._renderer is None or model is not self._rendered_model:
            if self._renderer is not None:
                self._past_rerenders += self._renderer.rerenders
                self._past_read_back_s += self._renderer.read_back_s
                self._renderer.close()
            xml = with_camera(self.model_xml(), self.env_args["env_name"], self.render_spec.camera)
            self._renderer = SceneRenderer(xml, self.render_spec)
            self._rendered_model = model
        self._renderer.sync(model, self.env.sim.data._data)
        return self._renderer.render()

    @property
    def rerenders(self) -> int:
        """Corrupt read-backs caught and re-rendered so far."""
        return self._past_rerenders + (0 if self._renderer is None else self._renderer.rerenders)

    @property
    def read_back_s(self) -> float:
        """Seconds spent reading frames back from GL so far (the rest of render() is drawing)."""
        return self._past_read_back_s + (0.0 if self._renderer is None else self._renderer.read_back_s)

    @property
    def action_dim(self) -> int:
        return int(self.env.action_dim)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self.env.close()
