"""The cluster learner opens its run folder through the embedded trainer's path (amprl.run_open): a bad clip leaves
no folder behind, a bad saved config is one line, and its checkpoint names its streams as the trainer's does."""

from __future__ import annotations

import uuid

import pytest

from amprl.checkpoint import load_checkpoint, save_checkpoint
from amprl.config import Config
from amprl.errors import AmprlError
from amprl.run_folder import CHECKPOINT, read_history
from tests.integration.cluster_procs import REDIS_URL, TINY


@pytest.fixture
def store():
    from cluster.store import Store

    s = Store(REDIS_URL, f"test-learner-folder-{uuid.uuid4().hex[:8]}")
    yield s
    s.clear_run()


def test_a_bad_clip_fails_the_learners_start_before_its_folder_exists(tmp_path, store):
    from learner.service import open_learner

    cfg = Config.load(None, [*TINY, f'motion.clips=["{tmp_path / "missing.txt"}"]'])
    with pytest.raises(AmprlError, match="missing.txt"):
        with open_learner(cfg, tmp_path / "run", store, resume=False, overwrite=False, device="cpu"):
            pass
    assert not (tmp_path / "run").exists()


def test_the_learners_checkpoint_resumes_and_a_bad_saved_config_is_one_line(tmp_path, store):
    from learner.service import open_learner

    cfg, run = Config.load(None, TINY), tmp_path / "run"
    with open_learner(cfg, run, store, resume=False, overwrite=False, device="cpu") as learner:
        learner.save()
    state = load_checkpoint(run / CHECKPOINT)
    assert state["driver"] == "cluster" and "torch_ppo_rng" in state and "torch_rng" not in state  # the trainer's key
    with open_learner(cfg, run, store, resume=True, overwrite=False, device="cpu") as learner:
        assert learner.incarnation == 1
    assert [h["event"] for h in read_history(run)] == ["start", "resume"]
    state["config"]["ppo"]["no_such_option"] = 1
    save_checkpoint(state, run / CHECKPOINT)
    with pytest.raises(AmprlError, match="saved config is not valid for this amprl"):
        with open_learner(cfg, run, store, resume=True, overwrite=False, device="cpu"):
            pass


def test_the_trainer_refuses_a_learners_folder_and_the_learner_a_trainers(tmp_path, store):
    from amprl.train import new_run, resumed_run
    from learner.service import open_learner

    cfg = Config.load(None, TINY)
    with new_run(cfg, tmp_path / "embedded") as trainer:
        trainer.save()
    with pytest.raises(AmprlError, match="continue it with amprl train --resume"):
        with open_learner(cfg, tmp_path / "embedded", store, resume=True, overwrite=False, device="cpu"):
            pass
    with open_learner(cfg, tmp_path / "cluster", store, resume=False, overwrite=False, device="cpu") as learner:
        learner.save()
    with pytest.raises(AmprlError, match="trained by the cluster driver"):
        with resumed_run(tmp_path / "cluster"):
            pass
