"""``dlr-hand demo`` without ROS: the processes it configures and how it judges a run."""

from __future__ import annotations

from pathlib import Path

from dlr_hand_control.demo import DEMO_LOCKSTEP_TIMEOUT_S, DemoOptions, build_config, judge
from dlr_hand_sim.plant import finger_joints


def _parameters(config, name: str) -> dict[str, object]:
    node = next(spec for spec in config.nodes if spec.name == name)
    return dict(node.parameters)


def test_hand_sim_waits_for_every_clock_reader_and_a_starved_controller(tmp_path: Path) -> None:
    """With a bag, four /clock readers (glove publisher, bridge, the recorder twice), without
    one two; the lockstep watchdog waits 5 s for a starved controller (1 s dropped the thumb
    for a step in CI) and the controllers run one per finger."""
    recorded = build_config(DemoOptions(), tmp_path / 'bag')
    sim = _parameters(recorded, 'hand_sim')
    assert sim['lockstep_clock_subscribers'] == 4
    assert sim['lockstep_timeout'] == DEMO_LOCKSTEP_TIMEOUT_S == 5.0
    assert recorded.sim_mode == 'lockstep'
    assert any(spec.name == 'bag_recorder' for spec in recorded.nodes)
    for finger in ('thumb', 'index', 'middle', 'ring'):
        assert _parameters(recorded, f'{finger}_controller')['joints'] == list(
            finger_joints(finger))
    unrecorded = build_config(DemoOptions(record=False), None)
    assert _parameters(unrecorded, 'hand_sim')['lockstep_clock_subscribers'] == 2
    assert not any(spec.name == 'bag_recorder' for spec in unrecorded.nodes)


def test_a_missing_step_makes_the_run_unhealthy() -> None:
    """One command step missing in the bag is enough for NOT HEALTHY (and none is healthy)."""
    gaps = {'joint_states': 0, 'motor_states': 0, 'motor_current_command': 3,
            'controller/state': 3}
    verdict = judge(None, nodes_ok=True, lost=0, recorded=True, contact_joints=(), gaps=gaps)
    assert not verdict.healthy
    failed = [name for name, ok, _ in verdict.checks if not ok]
    assert failed == ['no step missing in the bag']
    clean = judge(None, nodes_ok=True, lost=0, recorded=True, contact_joints=(),
                  gaps=dict.fromkeys(gaps, 0))
    assert clean.healthy
