"""Evaluation of policies: the episode runner's names (:mod:`eye_gym.runner`: records, runs,
fingerprints, record files; and :mod:`eye_gym.files`' atomic writes), importable from here.
"""

from eye_gym.files import atomic_write, current_umask, to_jsonable, write_csv, write_json
from eye_gym.runner import (
    FINGERPRINT_FORMAT,
    MAX_STEPS,
    REWARD_TOLERANCE,
    GroupTask,
    RecordFileError,
    SaccadeRecord,
    env_settings,
    fingerprint_differences,
    group_fingerprint,
    load_records,
    policy_fingerprint,
    run_group,
    run_group_timed,
    run_saccade,
    run_set,
    saccades_fingerprint,
    save_records,
    timed_call,
)

__all__ = [
    "FINGERPRINT_FORMAT", "MAX_STEPS", "REWARD_TOLERANCE", "GroupTask", "RecordFileError",
    "SaccadeRecord", "atomic_write", "current_umask", "env_settings", "fingerprint_differences",
    "group_fingerprint", "load_records", "policy_fingerprint", "run_group", "run_group_timed",
    "run_saccade", "run_set", "saccades_fingerprint", "save_records", "timed_call",
    "to_jsonable", "write_csv", "write_json",
]
