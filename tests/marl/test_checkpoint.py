"""marl.checkpoint: exact round trips, atomic writes, and one-line errors for bad files."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from marl.buffers import PrioritizedReplayBuffer
from marl.checkpoint import load_checkpoint, read_meta, save_checkpoint
from marl.core import Transitions
from marl.errors import CheckpointError, MarlError
from marl.learners.tabular import SARSA, TabularConfig

torch.set_num_threads(1)


def _state() -> dict:
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Tanh(), torch.nn.Linear(4, 2))
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    model(torch.ones(5, 3)).pow(2).sum().backward()
    optimiser.step()
    rng = np.random.default_rng(42)
    rng.random(3)
    generator = torch.Generator().manual_seed(7)
    torch.rand(2, generator=generator)
    return {
        "model": model.state_dict(),
        "optimiser": optimiser.state_dict(),
        "rng": rng.bit_generator.state,
        "torch_rng": generator.get_state(),
        "arrays": {"i16": np.arange(4, dtype=np.int16), "flags": np.array([True, False]), "f64": np.linspace(0, 1, 3)},
        "plain": [1, 2.5, "text", None, (3, 4)],
        "scalar": np.float32(1.5),
    }


def test_round_trip_is_exact_and_resumes_random_streams(tmp_path: Path) -> None:
    state = _state()
    path = save_checkpoint(tmp_path / "run" / "step_10.ckpt", state, {"step": 10, "game": "matrix/rps"})
    tensors, meta = load_checkpoint(path)
    assert meta == {"step": 10, "game": "matrix/rps"} and read_meta(path) == meta
    for key, value in state["model"].items():
        assert torch.equal(tensors["model"][key], value)
    assert tensors["optimiser"]["param_groups"] == state["optimiser"]["param_groups"]
    assert torch.equal(tensors["optimiser"]["state"][0]["exp_avg"], state["optimiser"]["state"][0]["exp_avg"])
    for key, array in state["arrays"].items():
        assert isinstance(tensors["arrays"][key], np.ndarray) and tensors["arrays"][key].dtype == array.dtype
        np.testing.assert_array_equal(tensors["arrays"][key], array)
    assert tensors["plain"] == [1, 2.5, "text", None, (3, 4)] and tensors["scalar"] == 1.5
    # The numpy and torch generators continue exactly where they were saved.
    rng = np.random.default_rng()
    rng.bit_generator.state = tensors["rng"]
    expected = np.random.default_rng(42)
    expected.random(3)
    assert rng.random() == expected.random()
    generator = torch.Generator()
    generator.set_state(tensors["torch_rng"])
    reference = torch.Generator().manual_seed(7)
    torch.rand(2, generator=reference)
    assert torch.equal(torch.rand(3, generator=generator), torch.rand(3, generator=reference))
    # The header is one JSON line: the metadata can be read without Python.
    header = json.loads(path.read_bytes().split(b"\n", 1)[0])
    assert header["format"] == "marl-checkpoint" and header["meta"]["step"] == 10


def test_learner_and_buffer_states_survive_a_checkpoint(tmp_path: Path) -> None:
    learner = SARSA(TabularConfig(num_actions=2, alpha=0.5))
    learner.observe(Transitions(obs=np.array([0, 1]), actions=np.array([1, 0]), rewards=np.array([1.0, 2.0], np.float32),
                                next_obs=np.array([1, 2]), terminated=np.zeros(2, bool), truncated=np.zeros(2, bool),
                                info={"env_index": np.array([0, 1])}))
    learner.update()
    buffer = PrioritizedReplayBuffer(4)
    buffer.add(Transitions(obs=np.zeros((3, 2)), actions=np.arange(3), rewards=np.arange(3.0), next_obs=np.ones((3, 2)),
                           terminated=np.zeros(3, bool), truncated=np.zeros(3, bool)))
    buffer.update_priorities(np.arange(3), np.array([0.5, 1.0, 2.0]))
    save_checkpoint(tmp_path / "c.ckpt", {"learner": learner.state_dict(), "buffer": buffer.state_dict()})
    tensors, _ = load_checkpoint(tmp_path / "c.ckpt")
    restored = SARSA(TabularConfig(num_actions=2, alpha=0.5))
    restored.load_state_dict(tensors["learner"])
    assert restored.state_dict()["waiting"]["s"].tolist() == learner.state_dict()["waiting"]["s"].tolist()
    restored_buffer = PrioritizedReplayBuffer(4)
    restored_buffer.load_state_dict(tensors["buffer"])
    np.testing.assert_allclose(restored_buffer.probabilities(np.arange(3)), buffer.probabilities(np.arange(3)))


def test_overwriting_is_atomic_and_leaves_no_temporary_files(tmp_path: Path) -> None:
    path = tmp_path / "latest.ckpt"
    save_checkpoint(path, {"x": torch.zeros(2)}, {"step": 1})
    save_checkpoint(path, {"x": torch.ones(2)}, {"step": 2})
    assert os.listdir(tmp_path) == ["latest.ckpt"]
    assert load_checkpoint(path)[1] == {"step": 2}
    # A save that fails (unstorable value, non-JSON meta) leaves the previous checkpoint intact.
    with pytest.raises(CheckpointError, match="tensors.bad"):
        save_checkpoint(path, {"bad": object()}, {"step": 3})
    with pytest.raises(CheckpointError, match="JSON"):
        save_checkpoint(path, {"x": torch.ones(2)}, {"loss": float("nan")})
    assert os.listdir(tmp_path) == ["latest.ckpt"] and load_checkpoint(path)[1] == {"step": 2}


def test_missing_truncated_and_corrupt_files_raise_one_line_errors(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "good.ckpt", _state(), {"step": 1})
    data = path.read_bytes()
    cases = {
        "missing.ckpt": None,
        "truncated.ckpt": data[: len(data) - 100],
        "header_only.ckpt": data[: data.index(b"\n") - 5],
        "flipped.ckpt": data[:-50] + bytes([data[-50] ^ 0xFF]) + data[-49:],
        "garbage.ckpt": b"not a checkpoint at all\n\x00\x01",
        "raw_torch.ckpt": b"PK\x03\x04 torch zip without our header",
        "empty.ckpt": b"",
    }
    messages = {
        "missing.ckpt": "does not exist",
        "truncated.ckpt": "truncated",
        "header_only.ckpt": "not a marl checkpoint",
        "flipped.ckpt": "corrupt",
        "garbage.ckpt": "not a marl checkpoint",
        "raw_torch.ckpt": "not a marl checkpoint",
        "empty.ckpt": "not a marl checkpoint",
    }
    for name, content in cases.items():
        target = tmp_path / name
        if content is not None:
            target.write_bytes(content)
        with pytest.raises(CheckpointError, match=messages[name]) as caught:
            load_checkpoint(target)
        assert "\n" not in str(caught.value) and isinstance(caught.value, MarlError)
    with pytest.raises(CheckpointError, match="directory"):
        load_checkpoint(tmp_path)


class _Sneaky:
    """An object whose unpickling would call a function: weights_only loading must refuse it."""

    def __reduce__(self):
        return (os.getcwd, ())


def test_a_well_formed_file_with_pickled_code_is_refused(tmp_path: Path) -> None:
    import hashlib
    import io

    buffer = io.BytesIO()
    torch.save({"payload": _Sneaky()}, buffer)
    payload = buffer.getvalue()
    header = {"format": "marl-checkpoint", "version": 1, "sha256": hashlib.sha256(payload).hexdigest(),
              "payload_bytes": len(payload), "meta": {}}
    path = tmp_path / "sneaky.ckpt"
    path.write_bytes(json.dumps(header).encode() + b"\n" + payload)
    with pytest.raises(CheckpointError, match="cannot be loaded") as caught:
        load_checkpoint(path)
    assert "\n" not in str(caught.value)


def test_zero_dimensional_and_strided_arrays_keep_their_shape(tmp_path: Path) -> None:
    tree = {"scalar": np.array(8), "column": np.arange(6, dtype=np.int16).reshape(2, 3)[:, 1], "empty": np.zeros((0, 2))}
    save_checkpoint(tmp_path / "c.pt", tree)
    loaded, _ = load_checkpoint(tmp_path / "c.pt")
    for key, value in tree.items():
        assert loaded[key].shape == value.shape and loaded[key].dtype == value.dtype
        np.testing.assert_array_equal(loaded[key], value)


def test_state_fields_check_types_and_name_the_field() -> None:
    from marl.checkpoint import StateFields

    fields = StateFields({"n": 3, "flag": True, "obs": np.zeros(2, np.float32), "mask": np.ones(3, np.int8),
                          "none": None, "text": np.array(["a"]), "who": {"player_0": 1, "ghost": 2}}, "state.part")
    assert fields.count("n") == 3 and fields.get("flag", bool) is True and fields.mask("none") is None
    assert fields.array("obs").dtype == np.float32 and fields.mask("mask").tolist() == [1, 1, 1]
    for call, message in [
        (lambda: fields.get("missing", int), r"^state.part.missing: missing$"),
        (lambda: fields.count("flag"), r"^state.part.flag: expected int, got bool$"),
        (lambda: fields.array("text"), r"^state.part.text: dtype <U1 is not numeric$"),
        (lambda: fields.mask("obs"), r"^state.part.obs: an action mask is a 1-d int8 array$"),
        (lambda: fields.agents("who", {"player_0"}), r"^state.part.who: unknown agents \['ghost'\]$"),
        (lambda: StateFields([1], "state.list"), r"^state.list: expected a dict, got list$"),
    ]:
        with pytest.raises(CheckpointError, match=message):
            call()
    with pytest.raises(CheckpointError, match=r"^state.part.n: -3 is negative$"):
        StateFields({"n": -3}, "state.part").count("n")
