"""Typed configuration: every default lives here, once.

``Config`` is the whole run; it loads from YAML (``Config.from_yaml``), takes dotted overrides
(``env.num_envs=32``) and is saved resolved into each run folder. Unknown keys are errors.
Sources of defaults: [paper] = AMP paper Table 4 / §6–8, [code] = the authors' released DeepMimic
AMP files, [cpu] = sized for a 2-core CPU box (the GPU anchors use 4096 envs). Reading YAML and ``--set`` is
:mod:`amprl.config_load`; what a resume may change, :mod:`amprl.config_resume`; how older saved configs read,
:mod:`amprl.config_compat`.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, model_validator

from amprl.config_compat import RETIRED, RUN_CONFIG_BEFORE, refuse_retired, strip_retired  # noqa: F401
from amprl.config_load import load_model
from amprl.download import DEEPMIMIC_CHARACTERS

CONFIG_VERSION = 2  # the layout of saved configs (Config.config_version): 2 since the retired options went


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class EnvConfig(_Strict):
    num_envs: int = Field(64, ge=1, description="characters simulated together [cpu]")
    backend: Literal["mujoco", "warp"] = Field("mujoco", description="simulator: C MuJoCo (one MjData per env) or "
                                               "MuJoCo Warp (all envs batched on warp_device; the `warp` extra)")
    warp_device: str = Field("cpu", description="Warp device of backend=warp: cpu, or cuda / cuda:N on a GPU")
    warp_loop: Literal["auto", "host", "device"] = Field(
        "auto", description="backend=warp, embedded trainer: where observations, Φ, rewards, terminations and resets "
        "run: on the Warp device with no host copy per step (style and heading tasks; amprl.env.device_loop) or on "
        "the host (every task); auto: device when warp_device is a GPU the learner (--device) is on")
    warp_contacts_per_env: int = Field(64, ge=1, description="backend=warp: contacts allocated per env")
    warp_constraints_per_env: int = Field(400, ge=1, description="backend=warp: constraint rows allocated per env")
    control_hz: float = Field(30.0, gt=0, description="policy rate [paper §8.1]")
    sim_substeps: int = Field(8, ge=1, description="physics steps per control step (model timestep 1/240 s)")
    episode_steps: int = Field(300, ge=1, description="time limit in control steps (10 s) → truncation")
    episode_steps_start: int | None = Field(None, ge=1, description="time-limit curriculum: the limit at 0 trained "
                                            "samples, growing to episode_steps over episode_anneal_samples (shaped by episode_anneal_power) "
                                            "(None: no curriculum) [code: DeepMimic's AMP args anneal 0.5 s → 20 s "
                                            "over 32M samples]")
    episode_anneal_samples: int = Field(0, ge=0, description="trained samples over which the time limit grows from "
                                        "episode_steps_start to episode_steps")
    episode_anneal_power: float = Field(1.0, gt=0, description="shape of that growth: the limit is start + (end - "
                                        "start) x (samples / episode_anneal_samples)^power; 1 = linear [code: "
                                        "DeepMimic's cAnnealer pow, power 4 in its AMP args: 0.69 s at 10M of 32M]")
    default_pose_prob: float = Field(0.0, ge=0, le=1, description="share of resets to the standing pose instead of "
                                     "a random reference state (RSI) [paper: RSI; measured on heading at 3M, seed 0: "
                                     "1.0 gave return 0.181 vs RSI's 0.312, docs/experiments/paper-tasks.md]")
    reset_max_dof_vel: float = Field(20.0, gt=0, description="rad/s; reference hinge rates are clamped to this at reset")
    early_termination: bool | Literal["auto"] = Field(
        "auto", description="end an episode when a non-foot body touches the ground; auto: an episode started from a "
        "contact-rich clip (one whose own non-foot bodies go 1 cm into the floor, e.g. roll) is exempt until that "
        "clip, played on from the episode's start, ends [measured: exempting the whole episode let the obstacles "
        "policy earn its return lying down, docs/experiments/paper-tasks.md]")
    termination_grace_steps: int = Field(5, ge=0, description="control steps after reset without early termination")
    fall_contact_bodies: list[str] | None = Field(None, description="bodies whose ground contact ends an episode (None: all but the feet)")
    num_amp_obs_steps: int = Field(2, ge=2, description="states per discriminator sample: (s, s') = 2 [paper]")
    world_root: bool | None = Field(None, description="the root's own rotation and linear and angular velocity in "
                                    "world axes, in the policy's observation and in Φ, so the policy sees and D judges "
                                    "which way the character faces (every other body stays in the heading frame); None: "
                                    "the task's (TASK_WORLD_ROOT: style and track in world axes, the goal tasks in the "
                                    "heading frame) [code: DeepMimic's single-clip runs, RecordWorldRootRot true and "
                                    "enable_amp_obs_local_root false; its task runs the heading frame; measured on walk, "
                                    "3 seeds at 3M: 0.056 m vs 0.155 m in the heading frame, docs/results.md]")
    action_nan: Literal["reject", "zero"] = Field("reject", description="NaN actions: raise an error, or replace by 0")


class TaskConfig(_Strict):
    name: Literal["style", "heading", "location", "dribble", "strike", "obstacles", "track"] = Field(
        "style", description="track: DeepMimic's motion tracking (the paper's Table 3 baseline, docs/tasks.md), "
        "the others the paper's §7 tasks")
    # heading / obstacles
    speed_min: float = Field(1.0, ge=0, description="target speed range, m/s [paper: 1–5]")
    speed_max: float = Field(5.0, ge=0)
    resample_steps_min: int = Field(150, ge=1, description="goal re-sampled after a random number of control steps")
    resample_steps_max: int = Field(300, ge=1)
    # location / dribble / strike
    target_distance_max: float = Field(10.0, gt=0, description="targets within this distance, m [paper]")
    location_speed: float = Field(1.0, ge=0, description="v* minimum speed towards the target, m/s [paper]")
    # dribble
    dribble_rule: Literal["paper", "code"] = Field(
        "paper", description="dribble's r_G: paper = Eqs. 13-17 (r_bp on the ball, squared distance); code = the "
        "authors' SceneDribbleAMP: r_bp = exp(-0.5 |x* - x_ball|), un-squared, and all four terms 1 while the ball is "
        "within dribble_success_distance of x* and the CoM within 2 m of the ball [AMP-paper-facts 1.3]")
    dribble_success_distance: float = Field(0.5, gt=0, description="m, the code rule's success radius [code: "
                                            "target_succ_dist 0.5 in its location arguments]")
    # strike
    strike_body: str = Field("right_hand", description="end effector that must hit the target")
    strike_rule: Literal["paper", "code"] = Field(
        "paper", description="strike's targets and hit: paper = Eq. 18, targets uniform over the disc 1 m to "
        "target_distance_max, 0.9-1.3 m high, a hit moves the effector towards the target centre; code = the "
        "authors' SceneStrikeAMP: 60 % of targets 0.6-1.1 m ahead (within 0.5 rad of the heading), the rest at a "
        "distance uniform in 0.6 m to target_distance_max, all 1.2-1.4 m high; a hit is the effector's speed along "
        "the horizontal root-to-target direction; r_near's speed term clamped then squared; r_far's speed term "
        "exp(-4 err^2), 0 when moving away [AMP-paper-facts 1.4]")
    hit_radius: float = Field(0.2, gt=0, description="m [code]")
    hit_speed: float = Field(1.5, gt=0, description="m/s towards the target [code]")
    near_distance: float = Field(1.375, gt=0, description="m [paper]; the code uses 1.4")
    # obstacles
    terrain_seed: int = 0
    course_speed: float = Field(2.0, gt=0, description="v* along the course, m/s (not stated in the paper)")
    observe_ceiling: bool = Field(True, description="add 100 overhead-clearance samples to the height map")
    # track
    track_termination_distance: float | None = Field(None, gt=0, description="track: end an episode (as a fall) "
                                                     "when the mean distance of the body origins to the reference "
                                                     "exceeds this, m; none: falls only [DeepMimic's code]")

    @model_validator(mode="after")
    def _ranges(self):
        for lo, hi in (("speed_min", "speed_max"), ("resample_steps_min", "resample_steps_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ValueError(f"{lo} ({getattr(self, lo)}) must not exceed {hi} ({getattr(self, hi)})")
        return self


NAMED_CHARACTERS = tuple(f"deepmimic:{c}" for c in DEEPMIMIC_CHARACTERS)


class CharacterConfig(_Strict):
    """The simulated character: its model, DoF layout, key bodies, feet and PD gains (amprl.character)."""

    name: str = Field("humanoid", description="humanoid (amprl's DeepMimic humanoid3d MJCF), deepmimic:dog3d (the "
                      "paper's dog, fetched and converted on first use), or the path of an MJCF written by `amprl "
                      "characters convert` (its mapping file beside it; docs/characters.md); a path is stored absolute")

    @model_validator(mode="after")
    def _absolute(self):
        if self.name.endswith(".xml"):
            p = Path(self.name).expanduser()
            if not p.is_file():
                raise ValueError(f"character.name: no MJCF at {p}")
            absolute = str(p.resolve())
            if absolute != self.name:
                self.name = absolute
        elif self.name != "humanoid" and self.name not in NAMED_CHARACTERS:
            raise ValueError(f"character.name must be humanoid, {', '.join(NAMED_CHARACTERS)} or the path of a "
                             f"converted MJCF (.xml), got {self.name!r}")
        return self


class MotionConfig(_Strict):
    clips: list[str] = Field(default_factory=lambda: ["builtin:walk"], description="files, folders or names (builtin:walk, deepmimic:walk)")
    weights: list[float] | None = Field(None, description="sampling weight per clip (default: equal)")


class PPOConfig(_Strict):
    hidden: list[int] = Field(default_factory=lambda: [1024, 512], description="policy and value MLP [paper]")
    log_std: float = Field(-2.9, description="fixed action log-std (σ ≈ 0.055 of the half range) [anchors]")
    learn_std: bool = False
    gamma: float | None = Field(None, gt=0, le=1, description="discount; None: the task's (TASK_DISCOUNT) [paper: "
                                "tasks 0.99, single-clip imitation 0.95]")
    lam: float = Field(0.95, ge=0, le=1, description="GAE / TD(λ) [paper]")
    clip: float = Field(0.2, gt=0, description="ratio clip [code; the paper prints 0.02]")
    epochs: int = Field(1, ge=1, description="passes over each rollout [code: 1; chosen with the authors' recipe, "
                        "docs/results.md]")
    minibatch_size: int = Field(256, ge=1, description="[paper, code: 256]")
    policy_lr: float = Field(5e-5, gt=0, description="Adam [cpu: the paper's SGD 2e-6–4e-6 needs 1e8 samples]")
    value_lr: float = Field(5e-4, gt=0, description="Adam")
    value_loss_weight: float = 1.0
    bound_loss_weight: float = Field(10.0, ge=0, description="penalty on action means outside [-1, 1] [anchors]")
    max_grad_norm: float = Field(1.0, gt=0)
    normalize_advantages: bool = True
    off_policy_weight_clip: float = Field(1.0, gt=0, description="lagged data (cluster): truncation of the "
                                          "π_prox/π_behaviour weight of the decoupled PPO objective [V-trace ρ̄]")


class AmpConfig(_Strict):
    loss: Literal["lsgan", "bce"] = Field("lsgan", description="lsgan = the paper's Eq. 8; bce = most anchors")
    hidden: list[int] = Field(default_factory=lambda: [1024, 512], description="discriminator MLP [paper]")
    learning_rate: float = Field(2.5e-6, gt=0, description="D step size [code: DiscStepSize 1e-5 in a loss a quarter "
                                 "of ours, tests/unit/test_recipes.py; adopted with the authors' recipe over 3 seeds, "
                                 "docs/results.md]")
    momentum: float = Field(0.9, ge=0, lt=1, description="momentum of D's SGD [paper 0.9]")
    updates_per_iteration: int | None = Field(None, ge=0, description="D minibatch steps per iteration (0: no D); "
                                              "None: derived from steps_per_batch [code]")
    batch_size: int = Field(256, ge=1, description="K reference + K policy samples per D step [paper]")
    steps_per_batch: float | None = Field(2.0, gt=0, description="when updates_per_iteration is not given, it is derived as "
                                   "the authors derive it: ceil(steps_per_batch x samples per iteration / batch_size) "
                                   "[code: DiscStepsPerBatch 2 → 32 steps per 4,096 samples; chosen with the "
                                   "authors' recipe over 3 seeds on walk and spinkick, docs/results.md]")
    grad_penalty: float = Field(40.0, ge=0, description="w_gp on 0.5 E|∇D|² [code: DiscGradPenalty 10 in a loss a "
                                "quarter of ours, tests/unit/test_recipes.py]")
    logit_reg: float = Field(0.1, ge=0, description="λ Σw² on the last layer's weights [code: DiscLogitRegWeight "
                             "0.05 on l2_loss, in our units]")
    weight_decay: float = Field(1e-3, ge=0, description="λ Σw² on all D weights [code: DiscWeightDecay 5e-4 on "
                                "l2_loss, in our units]")
    replay_size: int = Field(100_000, ge=1, description="policy-feature replay for D [DeepMimic: 100k with keep "
                             "probability 1, mostly the last ~25 iterations; measured: the anchors' 200k at 0.01 still "
                             "held 61 % of the first 200k samples at 10M (computed) and D scored 93-99 % of the current "
                             "policy as reference, docs/experiments/longer-horizon.md]")
    replay_keep_prob: float = Field(1.0, gt=0, le=1, description="once full, chance a new sample replaces a random "
                                    "old one [DeepMimic: 1.0; the IsaacGym anchors: 0.01 with 200k, the old default]")
    replay_iterations: int | None = Field(None, ge=1, description="replay size in iterations (× steps_per_iteration "
                                          "× num_envs transitions); overrides replay_size when set")
    current_batch_fraction: float = Field(0.0, ge=0, le=1, description="share of each D round's policy samples "
                                          "drawn from the newest batch instead of the replay [code: 0, D samples only "
                                          "its buffer; IsaacGym AMP: 0.5, the earlier default, docs/experiments/"
                                          "discriminator-defaults.md]")
    style_reward_scale: float = Field(2.0, gt=0, description="r_S multiplier [code: RewardScale 2; the paper has "
                                      "none; under the earlier D settings 2 measured worse on walk at 1.46M, one seed, "
                                      "docs/experiments/discriminator-health.md]")
    task_reward_weight: float | None = Field(None, ge=0, le=1, description="w_G (default: the task's; 0.5 tasks, 0 style); w_S = 1 − w_G")
    style_termination_reward: float | None = Field(None, ge=0, description="end an episode (as a fall: no "
                                                   "bootstrap) when the style reward stays below this for "
                                                   "style_termination_steps control steps [ProtoMotions; None: off]")
    style_termination_steps: int = Field(10, ge=1, description="control steps in a row below style_termination_reward")
    unseen_accuracy_band: tuple[float, float] = Field((0.3, 0.95), description="warn when D's accuracy on the batch "
                                                      "it scores (unseen by it) stays below low, or above high with "
                                                      "the style reward 0 on most of that batch (amprl.algo.health)")
    strength_patience: int = Field(20, ge=1, description="batches outside unseen_accuracy_band before the warning")
    @model_validator(mode="after")
    def _band(self):
        lo, hi = self.unseen_accuracy_band
        if not 0 <= lo < hi <= 1:
            raise ValueError(f"unseen_accuracy_band must be 0 <= low < high <= 1, got [{lo}, {hi}]")
        return self


class TrainConfig(_Strict):
    seed: int = Field(0, ge=0, description="random seed of the env, the policy's actions and the networks")
    steps_per_iteration: int = Field(64, ge=1, description="control steps per env per iteration (64 envs → 4096 samples [paper])")
    max_samples: int = Field(2_000_000, ge=1, description="stop after this many env steps (≈ 25 min on 2 CPU cores)")
    checkpoint_every: int = Field(25, ge=1, description="iterations between checkpoints")
    torch_threads: int = Field(2, ge=1, description="CPU threads for the learner's torch ops")
    overlap: bool | Literal["auto"] = Field(
        "auto", description="amprl train: collect the next rollout in a background thread while the update runs; "
        "its samples are one update old and train with the decoupled PPO objective (lag 1, as the cluster's "
        "max_policy_lag 1). auto: on when the process may use >= 2 cores, the env loop is the host's and style "
        "termination is off; the learner then takes min(torch_threads, cores - 1) threads, the collector one "
        "core (amprl.algo.overlap) [measured, docs/performance.md: amprl train 4,467 samples/s on 2 cores against "
        "2,339 on one; the learning cost of lag 1 on walk: see there]")
    precision: Literal["auto", "fp32", "bf16"] = Field(
        "auto", description="the networks' matmuls: bf16 = hidden layers under bf16 autocast, outputs, weights, "
        "optimiser state and losses fp32 (amprl.nn.precision); auto = bf16 where the device computes it natively "
        "(AVX-512 BF16 or AMX CPUs, bf16 GPUs), else fp32. Every driver and service takes it, the actors too "
        "[measured, docs/performance.md: the PPO update 1.8x and a whole iteration 1.34x faster on this box's "
        "Zen 4 core; learning on walk against fp32 over 3 seeds: see there]")
    rollout_policy: Literal["device", "host"] = Field(
        "device", description="amprl train --device cuda: where the env's policy runs. device: the learner's own "
        "(each control step sends the observations there and the means back, ~1 MB per 1,000 envs; noise is drawn on "
        "the host); host: a CPU copy refreshed after every update, as an actor's is (no per-step transfer, the MLP on "
        "the CPU cores) [unmeasured on a GPU: bench/gpu.py times both]")


class ClusterConfig(_Strict):
    """The distributed service (``amprl cluster up``, compose, Kubernetes): addresses, sizes, limits."""

    redis_url: str | None = Field(None, description="redis://[:password@]host:port/db for weights, heartbeats and the "
                                  "run registry; None: `cluster up` starts a redis-server child on a free port")
    host: str = Field("127.0.0.1", description="address the servers bind to and `cluster up` connects to")
    replay_port: int = Field(50051, ge=0, le=65535, description="gRPC port of the replay service (0: any free port)")
    learner_port: int = Field(50052, ge=0, le=65535, description="gRPC port of the learner (health + status)")
    discriminator_port: int = Field(50053, ge=0, le=65535, description="gRPC port of the discriminator (health + status)")
    actors: int = Field(2, ge=1, description="actor processes `cluster up` starts")
    actor_num_envs: int | None = Field(None, ge=1, description="envs per actor (default: env.num_envs / actors)")
    queue_capacity_batches: int = Field(3, ge=1, description="PPO queue capacity, in learner batches "
                                        "(steps_per_iteration × num_envs transitions each); inserts block when full")
    max_policy_lag: int = Field(0, ge=0, description="segments collected by a policy more than this many learner "
                                "updates old are dropped and counted [Sample Factory]; 0: strictly on-policy, as "
                                "`amprl train` [measured, docs/experiments/cluster.md: lag 1 learned worse per sample]; 1 lets one "
                                "actor collect while the learner updates")
    amp_rounds_behind: int = Field(4, ge=1, description="inserts block when the discriminator is this many D rounds "
                                   "behind the embedded sample-to-insert ratio (it can never run ahead of it)")
    insert_window: int = Field(4, ge=1, description="messages an actor may have in flight unacknowledged (credits)")
    wire_format: Literal["compact", "full"] = Field("compact", description="how actors encode segments: compact "
                                                    "sends each state once (obs[t] = next_obs[t-1], AMP rows = the "
                                                    "previous row shifted by one frame, except after resets) "
                                                    "[measured, docs/experiments/cluster.md: bytes per transition]; full sends every "
                                                    "obs and AMP row (the replay takes both)")
    message_bytes: int = Field(2_000_000, ge=10_000, description="target size of one Insert message (segments are packed up to it)")
    max_message_bytes: int = Field(64 * 2**20, ge=2**20, description="gRPC max send/receive message size on every channel")
    sample_timeout_seconds: float = Field(60.0, gt=0, description="deadline of SamplePPO / SampleAMP calls")
    heartbeat_seconds: float = Field(2.0, gt=0, description="actors refresh their heartbeat key this often")
    heartbeat_ttl_seconds: float = Field(10.0, gt=0, description="an actor without a heartbeat this long is not live")
    redis_outage_seconds: float = Field(10.0, ge=0, description="every role retries a Redis call about this long "
                                        "(a Redis restart) before it gives up with an error naming Redis")
    token_file: str | None = Field(None, description="file holding the bearer token every RPC must carry (None: no auth)")
    tls_cert: str | None = Field(None, description="PEM certificate of the servers (TLS on when set, with tls_key)")
    tls_key: str | None = Field(None, description="PEM private key of tls_cert")
    tls_ca: str | None = Field(None, description="PEM CA: clients verify servers with it; servers then also require "
                               "client certificates signed by it (mutual TLS)")
    restart_budget: int = Field(5, ge=0, description="`cluster up`: restarts of each role before the cluster stops "
                                "with a line naming it (compose's `restart: unless-stopped` and a k8s Deployment "
                                "restart without limit, with their own backoff)")
    restart_backoff_seconds: float = Field(1.0, ge=0, description="`cluster up`: wait before a role's first restart; "
                                           "doubled at each further restart of it, capped at 30 s (k8s: 10 s, doubling "
                                           "to 5 min)")
    checkpoint_every_rounds: int = Field(50, ge=1, description="discriminator: D rounds between its checkpoints")
    learner_threads: int = Field(2, ge=1, description="torch threads of the learner (actors use 1) [measured, "
                                 "docs/experiments/cluster.md: with lag 0 actors wait during the update, and 2 threads took 2 "
                                 "actors from 0.90x to 1.33x embedded on 2 cores]")
    discriminator_threads: int = Field(1, ge=1, description="torch threads of the discriminator")


# The discount each task trains with when ppo.gamma is not set [paper appendix: 0.99 for the tasks,
# 0.95 for single-clip imitation; DeepMimic's AMP agent: "Discount": 0.95].
TASK_DISCOUNT = {"style": 0.95, "heading": 0.99, "location": 0.99, "dribble": 0.99, "strike": 0.99, "obstacles": 0.99,
                 "track": 0.95}  # (track: DeepMimic's ct_agent_humanoid_ppo.txt "Discount": 0.95)


# Whether the root is seen in world axes when env.world_root is not set: as the authors' controller files for
# each kind of run (humanoid3d_rot_ctrl.txt, single-clip AMP and tracking: RecordWorldRootRot true; their task
# controllers: the heading frame, which a goal in the heading frame needs).
TASK_WORLD_ROOT = {"style": True, "track": True, "heading": False, "location": False, "dribble": False,
                   "strike": False, "obstacles": False}


def resolved_world_root(world_root: bool | None, task: str) -> bool:
    """``env.world_root`` as a run uses it: the value given, else the task's (``TASK_WORLD_ROOT``)."""
    return TASK_WORLD_ROOT[task] if world_root is None else world_root


class Config(_Strict):
    env: EnvConfig = Field(default_factory=EnvConfig)
    config_version: int = Field(CONFIG_VERSION, description="the layout of a saved config: 2 since the retired "
                                "options went (2026-12-21); a saved config without it is older")
    _retired: dict = PrivateAttr(default_factory=dict)  # (see Config.retired)
    task: TaskConfig = Field(default_factory=TaskConfig)
    character: CharacterConfig = Field(default_factory=CharacterConfig)
    motion: MotionConfig = Field(default_factory=MotionConfig)
    ppo: PPOConfig = Field(default_factory=PPOConfig)
    amp: AmpConfig = Field(default_factory=AmpConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)
    cluster: ClusterConfig = Field(default_factory=ClusterConfig)

    @model_validator(mode="after")
    def _task_defaults(self):
        if self.ppo.gamma is None:  # resolved once here: the saved config.yaml states the discount used
            self.ppo.gamma = TASK_DISCOUNT[self.task.name]
        self.env.world_root = resolved_world_root(self.env.world_root, self.task.name)
        if self.amp.updates_per_iteration is None:  # (derived here, so the saved config states the D steps it ran)
            if self.amp.steps_per_batch is None:
                raise ValueError("amp.updates_per_iteration and amp.steps_per_batch are both unset: give one")
            self.amp.updates_per_iteration = self.derived_disc_steps()
        e = self.env
        if e.episode_steps_start is not None and e.episode_steps_start > e.episode_steps:
            raise ValueError(f"env.episode_steps_start ({e.episode_steps_start}) must not exceed env.episode_steps "
                             f"({e.episode_steps})")
        return self

    def derived_disc_steps(self) -> int:
        """D steps per iteration as the authors derive them: ceil(steps_per_batch x samples / batch_size)."""
        samples = self.train.steps_per_iteration * self.env.num_envs
        return math.ceil(self.amp.steps_per_batch * samples / self.amp.batch_size)

    @classmethod
    def load(cls, path=None, overrides=None) -> "Config":
        return load_model(cls, path, overrides)

    @classmethod
    def load_run(cls, path, overrides=None) -> "Config":
        """A run folder's ``config.yaml`` (a full dump of the config it was started with), plus ``overrides``.
        A key the dump lacks was added to amprl after the run started: it takes the value that reproduces
        what the run trained with (:data:`RUN_CONFIG_BEFORE`), not today's default; a retired key is dropped
        (:data:`RETIRED`; :attr:`retired` keeps those whose value differs from what amprl now does)."""
        cfg = load_model(cls, path, overrides, saved=True)
        given = {o.split("=", 1)[0] for o in overrides or ()}
        if (cfg.amp.steps_per_batch is not None and "amp.updates_per_iteration" not in given
                and given & {"amp.steps_per_batch", "amp.batch_size", "train.steps_per_iteration"}):
            cfg.amp.updates_per_iteration = cfg.derived_disc_steps()  # (the saved count was derived from these)
        return cfg.as_saved(yaml.safe_load(Path(path).read_text()) or {}, given)

    @classmethod
    def from_saved(cls, data: dict) -> "Config":
        """The config a checkpoint saved (``model_dump``), read as :meth:`load_run` reads a config.yaml."""
        data = copy.deepcopy(data)
        retired = strip_retired(data)
        cfg = cls.model_validate(data).as_saved(data)
        cfg._retired = retired
        return cfg

    @property
    def retired(self) -> dict:
        """Retired options this (saved) config held at another value than amprl now always uses: the run
        trained differently from what this amprl would do (it evaluates; it does not resume)."""
        return dict(self._retired)

    def as_saved(self, raw: dict, given=frozenset()) -> "Config":
        for key, old in RUN_CONFIG_BEFORE.items():
            section, name = key.split(".")
            if isinstance(raw.get(section), dict) and name not in raw[section] and key not in given:
                setattr(getattr(self, section), name, old)
        return self

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)
