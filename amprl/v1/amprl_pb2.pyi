from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Tensor(_message.Message):
    __slots__ = ("dtype", "shape", "data")
    DTYPE_FIELD_NUMBER: _ClassVar[int]
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    dtype: str
    shape: _containers.RepeatedScalarFieldContainer[int]
    data: bytes
    def __init__(self, dtype: _Optional[str] = ..., shape: _Optional[_Iterable[int]] = ..., data: _Optional[bytes] = ...) -> None: ...

class PolicyVersion(_message.Message):
    __slots__ = ("incarnation", "updates")
    INCARNATION_FIELD_NUMBER: _ClassVar[int]
    UPDATES_FIELD_NUMBER: _ClassVar[int]
    incarnation: int
    updates: int
    def __init__(self, incarnation: _Optional[int] = ..., updates: _Optional[int] = ...) -> None: ...

class EpisodeStats(_message.Message):
    __slots__ = ("length", "task_return", "normalized_task_return", "terminated")
    LENGTH_FIELD_NUMBER: _ClassVar[int]
    TASK_RETURN_FIELD_NUMBER: _ClassVar[int]
    NORMALIZED_TASK_RETURN_FIELD_NUMBER: _ClassVar[int]
    TERMINATED_FIELD_NUMBER: _ClassVar[int]
    length: Tensor
    task_return: Tensor
    normalized_task_return: Tensor
    terminated: Tensor
    def __init__(self, length: _Optional[_Union[Tensor, _Mapping]] = ..., task_return: _Optional[_Union[Tensor, _Mapping]] = ..., normalized_task_return: _Optional[_Union[Tensor, _Mapping]] = ..., terminated: _Optional[_Union[Tensor, _Mapping]] = ...) -> None: ...

class Segment(_message.Message):
    __slots__ = ("obs", "next_obs", "actions", "log_probs", "task_rewards", "amp_obs", "terminated", "truncated", "policy_version", "actor_id", "env_index", "episodes", "obs_restart", "obs_restart_steps", "amp_frames", "amp_restart", "amp_restart_steps")
    OBS_FIELD_NUMBER: _ClassVar[int]
    NEXT_OBS_FIELD_NUMBER: _ClassVar[int]
    ACTIONS_FIELD_NUMBER: _ClassVar[int]
    LOG_PROBS_FIELD_NUMBER: _ClassVar[int]
    TASK_REWARDS_FIELD_NUMBER: _ClassVar[int]
    AMP_OBS_FIELD_NUMBER: _ClassVar[int]
    TERMINATED_FIELD_NUMBER: _ClassVar[int]
    TRUNCATED_FIELD_NUMBER: _ClassVar[int]
    POLICY_VERSION_FIELD_NUMBER: _ClassVar[int]
    ACTOR_ID_FIELD_NUMBER: _ClassVar[int]
    ENV_INDEX_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    OBS_RESTART_FIELD_NUMBER: _ClassVar[int]
    OBS_RESTART_STEPS_FIELD_NUMBER: _ClassVar[int]
    AMP_FRAMES_FIELD_NUMBER: _ClassVar[int]
    AMP_RESTART_FIELD_NUMBER: _ClassVar[int]
    AMP_RESTART_STEPS_FIELD_NUMBER: _ClassVar[int]
    obs: Tensor
    next_obs: Tensor
    actions: Tensor
    log_probs: Tensor
    task_rewards: Tensor
    amp_obs: Tensor
    terminated: Tensor
    truncated: Tensor
    policy_version: PolicyVersion
    actor_id: str
    env_index: int
    episodes: EpisodeStats
    obs_restart: Tensor
    obs_restart_steps: Tensor
    amp_frames: Tensor
    amp_restart: Tensor
    amp_restart_steps: Tensor
    def __init__(self, obs: _Optional[_Union[Tensor, _Mapping]] = ..., next_obs: _Optional[_Union[Tensor, _Mapping]] = ..., actions: _Optional[_Union[Tensor, _Mapping]] = ..., log_probs: _Optional[_Union[Tensor, _Mapping]] = ..., task_rewards: _Optional[_Union[Tensor, _Mapping]] = ..., amp_obs: _Optional[_Union[Tensor, _Mapping]] = ..., terminated: _Optional[_Union[Tensor, _Mapping]] = ..., truncated: _Optional[_Union[Tensor, _Mapping]] = ..., policy_version: _Optional[_Union[PolicyVersion, _Mapping]] = ..., actor_id: _Optional[str] = ..., env_index: _Optional[int] = ..., episodes: _Optional[_Union[EpisodeStats, _Mapping]] = ..., obs_restart: _Optional[_Union[Tensor, _Mapping]] = ..., obs_restart_steps: _Optional[_Union[Tensor, _Mapping]] = ..., amp_frames: _Optional[_Union[Tensor, _Mapping]] = ..., amp_restart: _Optional[_Union[Tensor, _Mapping]] = ..., amp_restart_steps: _Optional[_Union[Tensor, _Mapping]] = ...) -> None: ...

class InsertRequest(_message.Message):
    __slots__ = ("actor_id", "seq_no", "segments", "flush")
    ACTOR_ID_FIELD_NUMBER: _ClassVar[int]
    SEQ_NO_FIELD_NUMBER: _ClassVar[int]
    SEGMENTS_FIELD_NUMBER: _ClassVar[int]
    FLUSH_FIELD_NUMBER: _ClassVar[int]
    actor_id: str
    seq_no: int
    segments: _containers.RepeatedCompositeFieldContainer[Segment]
    flush: bool
    def __init__(self, actor_id: _Optional[str] = ..., seq_no: _Optional[int] = ..., segments: _Optional[_Iterable[_Union[Segment, _Mapping]]] = ..., flush: _Optional[bool] = ...) -> None: ...

class InsertResponse(_message.Message):
    __slots__ = ("acked_through", "credits", "duplicates_dropped")
    ACKED_THROUGH_FIELD_NUMBER: _ClassVar[int]
    CREDITS_FIELD_NUMBER: _ClassVar[int]
    DUPLICATES_DROPPED_FIELD_NUMBER: _ClassVar[int]
    acked_through: int
    credits: int
    duplicates_dropped: int
    def __init__(self, acked_through: _Optional[int] = ..., credits: _Optional[int] = ..., duplicates_dropped: _Optional[int] = ...) -> None: ...

class SamplePPORequest(_message.Message):
    __slots__ = ("min_transitions", "learner_version", "max_policy_lag")
    MIN_TRANSITIONS_FIELD_NUMBER: _ClassVar[int]
    LEARNER_VERSION_FIELD_NUMBER: _ClassVar[int]
    MAX_POLICY_LAG_FIELD_NUMBER: _ClassVar[int]
    min_transitions: int
    learner_version: PolicyVersion
    max_policy_lag: int
    def __init__(self, min_transitions: _Optional[int] = ..., learner_version: _Optional[_Union[PolicyVersion, _Mapping]] = ..., max_policy_lag: _Optional[int] = ...) -> None: ...

class SamplePPOResponse(_message.Message):
    __slots__ = ("segments", "stale_dropped")
    SEGMENTS_FIELD_NUMBER: _ClassVar[int]
    STALE_DROPPED_FIELD_NUMBER: _ClassVar[int]
    segments: _containers.RepeatedCompositeFieldContainer[Segment]
    stale_dropped: int
    def __init__(self, segments: _Optional[_Iterable[_Union[Segment, _Mapping]]] = ..., stale_dropped: _Optional[int] = ...) -> None: ...

class SampleAMPRequest(_message.Message):
    __slots__ = ("num_samples",)
    NUM_SAMPLES_FIELD_NUMBER: _ClassVar[int]
    num_samples: int
    def __init__(self, num_samples: _Optional[int] = ...) -> None: ...

class SampleAMPResponse(_message.Message):
    __slots__ = ("amp_obs", "ahead_transitions")
    AMP_OBS_FIELD_NUMBER: _ClassVar[int]
    AHEAD_TRANSITIONS_FIELD_NUMBER: _ClassVar[int]
    amp_obs: Tensor
    ahead_transitions: int
    def __init__(self, amp_obs: _Optional[_Union[Tensor, _Mapping]] = ..., ahead_transitions: _Optional[int] = ...) -> None: ...

class InfoRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class InfoResponse(_message.Message):
    __slots__ = ("queue_segments", "queue_transitions", "queue_capacity_transitions", "amp_table_size", "inserted_segments_total", "inserted_transitions_total", "consumed_segments_total", "consumed_transitions_total", "stale_dropped_segments_total", "duplicate_messages_total", "invalid_messages_total", "amp_samples_total", "double_consumed_total", "lost_transitions_total", "insert_blocked_seconds_total", "sample_blocked_seconds_total", "inserted_transitions_per_second", "consumed_transitions_per_second", "learner_version", "mean_consumed_policy_lag", "connected_actors", "incarnation", "amp_rounds_ahead_total", "amp_ahead_transitions_total")
    QUEUE_SEGMENTS_FIELD_NUMBER: _ClassVar[int]
    QUEUE_TRANSITIONS_FIELD_NUMBER: _ClassVar[int]
    QUEUE_CAPACITY_TRANSITIONS_FIELD_NUMBER: _ClassVar[int]
    AMP_TABLE_SIZE_FIELD_NUMBER: _ClassVar[int]
    INSERTED_SEGMENTS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    INSERTED_TRANSITIONS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    CONSUMED_SEGMENTS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    CONSUMED_TRANSITIONS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    STALE_DROPPED_SEGMENTS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    DUPLICATE_MESSAGES_TOTAL_FIELD_NUMBER: _ClassVar[int]
    INVALID_MESSAGES_TOTAL_FIELD_NUMBER: _ClassVar[int]
    AMP_SAMPLES_TOTAL_FIELD_NUMBER: _ClassVar[int]
    DOUBLE_CONSUMED_TOTAL_FIELD_NUMBER: _ClassVar[int]
    LOST_TRANSITIONS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    INSERT_BLOCKED_SECONDS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    SAMPLE_BLOCKED_SECONDS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    INSERTED_TRANSITIONS_PER_SECOND_FIELD_NUMBER: _ClassVar[int]
    CONSUMED_TRANSITIONS_PER_SECOND_FIELD_NUMBER: _ClassVar[int]
    LEARNER_VERSION_FIELD_NUMBER: _ClassVar[int]
    MEAN_CONSUMED_POLICY_LAG_FIELD_NUMBER: _ClassVar[int]
    CONNECTED_ACTORS_FIELD_NUMBER: _ClassVar[int]
    INCARNATION_FIELD_NUMBER: _ClassVar[int]
    AMP_ROUNDS_AHEAD_TOTAL_FIELD_NUMBER: _ClassVar[int]
    AMP_AHEAD_TRANSITIONS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    queue_segments: int
    queue_transitions: int
    queue_capacity_transitions: int
    amp_table_size: int
    inserted_segments_total: int
    inserted_transitions_total: int
    consumed_segments_total: int
    consumed_transitions_total: int
    stale_dropped_segments_total: int
    duplicate_messages_total: int
    invalid_messages_total: int
    amp_samples_total: int
    double_consumed_total: int
    lost_transitions_total: int
    insert_blocked_seconds_total: float
    sample_blocked_seconds_total: float
    inserted_transitions_per_second: float
    consumed_transitions_per_second: float
    learner_version: PolicyVersion
    mean_consumed_policy_lag: float
    connected_actors: int
    incarnation: int
    amp_rounds_ahead_total: int
    amp_ahead_transitions_total: int
    def __init__(self, queue_segments: _Optional[int] = ..., queue_transitions: _Optional[int] = ..., queue_capacity_transitions: _Optional[int] = ..., amp_table_size: _Optional[int] = ..., inserted_segments_total: _Optional[int] = ..., inserted_transitions_total: _Optional[int] = ..., consumed_segments_total: _Optional[int] = ..., consumed_transitions_total: _Optional[int] = ..., stale_dropped_segments_total: _Optional[int] = ..., duplicate_messages_total: _Optional[int] = ..., invalid_messages_total: _Optional[int] = ..., amp_samples_total: _Optional[int] = ..., double_consumed_total: _Optional[int] = ..., lost_transitions_total: _Optional[int] = ..., insert_blocked_seconds_total: _Optional[float] = ..., sample_blocked_seconds_total: _Optional[float] = ..., inserted_transitions_per_second: _Optional[float] = ..., consumed_transitions_per_second: _Optional[float] = ..., learner_version: _Optional[_Union[PolicyVersion, _Mapping]] = ..., mean_consumed_policy_lag: _Optional[float] = ..., connected_actors: _Optional[int] = ..., incarnation: _Optional[int] = ..., amp_rounds_ahead_total: _Optional[int] = ..., amp_ahead_transitions_total: _Optional[int] = ...) -> None: ...

class StatusRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class StatusResponse(_message.Message):
    __slots__ = ("role", "version", "samples", "samples_per_second", "run_dir")
    ROLE_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    SAMPLES_FIELD_NUMBER: _ClassVar[int]
    SAMPLES_PER_SECOND_FIELD_NUMBER: _ClassVar[int]
    RUN_DIR_FIELD_NUMBER: _ClassVar[int]
    role: str
    version: PolicyVersion
    samples: int
    samples_per_second: float
    run_dir: str
    def __init__(self, role: _Optional[str] = ..., version: _Optional[_Union[PolicyVersion, _Mapping]] = ..., samples: _Optional[int] = ..., samples_per_second: _Optional[float] = ..., run_dir: _Optional[str] = ...) -> None: ...
