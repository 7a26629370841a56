"""The phenomenon maps' script: its cells, files and the readings it writes into the README."""

from __future__ import annotations

import json

import numpy as np

from baselines.maps import (
    MAP_CLAIMS,
    ZWIDTH_EXPECTATIONS,
    main,
    summary,
    zwidth_plane,
    zwidth_summary,
    zwidth_variants,
)
from haptic_gym.sim.laws import pc_names
from haptic_gym.sim.params import PHANTOM, TimingParams


def test_summary_reads_the_cells_it_is_given() -> None:
    friction = [0.0, 0.5, 1.0]
    c3 = [[0.0, 0.25, 0.75], [0.0, 0.5, 0.25]]
    planes = {
        "mass_delay": {"y": [0.0, 0.5], "values": {key: [[1.0, 0.5], [0.0, 0.5]]
                                                   for key in (*pc_names(), *MAP_CLAIMS)}},
        "diolaiti": {"x": friction, "y": [0.0, 0.5], "preset": [0.4, 0.03],
                     "values": {"C1": [[0.5, 0.25, 0.0], [1.0, 0.5, 0.25]], "C2": c3,
                                "C3": c3, "C4": [[0.0] * 3, [0.0] * 3]}},
    }
    text = summary(planes, 4)
    assert "| zero | 0.75 | 0.25 |" in text and "| C3 | 0.75 | 0.25 |" in text
    assert "| baseline, claim | delay 0 | delay 0.5 |" in text
    assert ("C3 holds on half of the hands or more in 2 of 6 cells, at f_c / (K q) from 0.50 "
            "to 1.00; its best cell: 0.75 (f_c / (K q) 1.00, b / (K T) 0.00), where C1 holds on "
            "0.00.") in text
    assert "C4 holds on half of the hands or more in no cell." in text


def test_maps_script_writes_every_panel_and_the_readme_block(tmp_path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("head\n<!-- maps:start -->\nold\n<!-- maps:end -->\n"
                      "<!-- zwidth:start -->\nold\n<!-- zwidth:end -->\ntail\n")
    out, record = tmp_path / "figures", tmp_path / "maps.json"
    assert main(["--out", str(out), "--json", str(record), "--seeds", "1", "--cells", "2",
                 "--zwidth-seeds", "1", "--zwidth-cells", "2", "--no-progress",
                 "--readme", str(readme)]) == 0
    assert (out / "map_diolaiti.png").stat().st_size > 0
    assert (out / "map_mass_delay.png").stat().st_size > 0
    assert (out / "map_zwidth.png").stat().st_size > 0
    planes = json.loads(record.read_text())["planes"]
    for plane, shape in (("diolaiti", (2, 2)), ("mass_delay", (5, 2))):
        for key in (*pc_names(), *MAP_CLAIMS):
            grid = np.asarray(planes[plane]["values"][key])
            assert grid.shape == shape and np.all((grid >= 0) & (grid <= 1))
    assert sorted(planes["zwidth"]["values"]) == sorted(zwidth_variants())
    for grid in planes["zwidth"]["values"].values():
        grid = np.asarray(grid)
        assert grid.shape == (2, 2) and np.all((grid >= 0) & (grid <= 1))
    text = readme.read_text()
    assert text.startswith("head\n") and text.endswith("tail\n") and "\nold\n" not in text
    assert summary(planes, 1) in text
    assert zwidth_summary(planes["zwidth"], 1) in text


def test_zwidth_summary_reads_the_cells_it_is_given() -> None:
    # Columns log10 K = 2, 3, 4; rows B = 0, 10. A cell is renderable at 1.0 only.
    plane = {"x": [2.0, 3.0, 4.0], "y": [0.0, 10.0], "values": {
        "preset": [[1.0, 1.0, 0.5], [1.0, 0.75, 0.0]],
        "rigid": [[1.0, 1.0, 1.0], [1.0, 1.0, 0.0]],
        "no delay": [[1.0, 1.0, 0.5], [1.0, 0.75, 0.0]],
        "1 kHz": [[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]],
        "physical damping": [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]}}
    text = zwidth_summary(plane, 4)
    assert "| preset | 3 of 6 | 1000 | 10.0 | 0.71 |" in text
    assert "| rigid | 5 of 6 | 10000 | 10.0 | 0.83 |" in text
    assert "| 1 kHz | 0 of 6 | none | none | 0.08 |" in text
    assert "- rigid: renderable cells expected larger" in text
    assert "5 against 3, as expected." in text
    # A tie is not "larger"; no renderable cell compares as not as expected.
    assert "3 against 3, not as expected." in text
    assert "none against 1000 N/m, not as expected." in text
    assert "6 against 3, as expected." in text
    assert text.count("\n- ") == len(ZWIDTH_EXPECTATIONS)


def test_the_internal_mode_sets_the_virtual_damping_ceiling_and_it_scales_with_the_rate() -> None:
    # The Z-width plane's reading (docs/results.md): a damped wall (B = 19 N s/m, K = 300 N/m)
    # settles on every hand at 2 kHz and on the rigid counterpart at 1 kHz, and on none with
    # the flexible device at 1 kHz: the damping acts on the actuator side's 39 g behind the
    # cable, whose explicit delayed damping loop loses stability near B ~ m / T.
    import dataclasses

    from haptic_gym.sim.params import rigid_counterpart
    from haptic_gym.tasks.contact.claims import randomized_batch, settled
    from haptic_gym.tasks.contact.metrics import episode_metrics
    from haptic_gym.tasks.contact.rollout import rollout

    def fraction(device, timing) -> float:
        hands = [dataclasses.replace(s, timing=timing, ve=dataclasses.replace(
            s.ve, stiffness=300.0, damping=19.0)) for s in randomized_batch(
            "wall-contact", range(4), device)]
        return float(np.mean([settled(m) for m in episode_metrics(rollout(hands, "none"),
                                                                  hands)]))

    two_khz = TimingParams(servo_dt=5e-4, delay_steps=1)
    one_khz = TimingParams(servo_dt=1e-3, delay_steps=1)
    assert fraction(PHANTOM, two_khz) == 1.0
    assert fraction(rigid_counterpart(PHANTOM), one_khz) == 1.0
    assert fraction(PHANTOM, one_khz) == 0.0
    # Not only the 1 kHz loop's longer delay in seconds: with the 2 kHz loop's 0.5 ms (half a
    # sample) it still loses hands; without a delay it renders the wall on every hand.
    assert fraction(PHANTOM, TimingParams(servo_dt=1e-3).with_delay(0.5)) < 1.0
    assert fraction(PHANTOM, TimingParams(servo_dt=1e-3, delay_steps=0)) == 1.0


def test_zwidth_plane_cells_are_the_rollouts_they_summarise() -> None:
    plane = zwidth_plane([0], 2, show_progress=False)
    assert plane["x"] == [2.0, np.log10(30000.0)] and plane["y"] == [-2.0, 40.0]
    assert plane["preset"] == [np.log10(5000.0), 0.0]
    import dataclasses

    from haptic_gym.tasks.contact.claims import randomized_batch, settled
    from haptic_gym.tasks.contact.metrics import episode_metrics
    from haptic_gym.tasks.contact.rollout import rollout

    for name, (device, timing) in zwidth_variants().items():
        grid = np.asarray(plane["values"][name])
        assert np.all(np.isin(grid, (0.0, 1.0)))  # one hand: each cell 0 or 1
        # Row 1, column 0: B = 40 N s/m, K = 100 N/m, rolled out here on its own.
        (hand,) = randomized_batch("wall-contact", [0], device)
        cell = [dataclasses.replace(hand, timing=timing, ve=dataclasses.replace(
            hand.ve, stiffness=100.0, damping=40.0))]
        (metrics,) = episode_metrics(rollout(cell, "none"), cell)
        assert grid[1, 0] == float(settled(metrics)), name


def test_maps_script_refuses_too_few_hands_or_cells(capsys) -> None:
    for bad in (["--zwidth-cells", "1"], ["--zwidth-seeds", "0"], ["--cells", "1"]):
        assert main([*bad, "--no-progress"]) == 2
        assert "--zwidth-cells >= 2" in capsys.readouterr().err
