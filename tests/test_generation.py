"""The model's generation names its bits: a default run whose state moves fails here until
GENERATION and FINGERPRINT in ca_river/model/generation.py are renewed (and docs/ re-run)."""

from ca_river.model import generation
from conftest import build


def test_the_default_rules_give_the_bits_their_generation_records():
    scene, sets, steps = generation.FINGERPRINT_SCENE
    eng = build(list(sets), scene)
    eng.advance(steps)
    assert eng.mass_balance()["residual"] == 0
    got = generation.state_fingerprint(eng.state())
    assert got == generation.FINGERPRINT, (
        f"the default rules' bits moved (fingerprint {got}): if that is meant, start generation "
        f"{generation.GENERATION + 1} (GENERATION, HISTORY, FINGERPRINT) and re-run the experiments of docs/")


def test_a_folder_records_its_generation(tmp_path):
    assert generation.read_record(tmp_path) is None
    generation.write_record(tmp_path / "exp")
    assert generation.read_record(tmp_path / "exp") == generation.GENERATION
    assert "or older" in generation.describe(None)
