"""The studies ``motioncard sweep --example NAME`` writes as a spec to start from."""

EXAMPLES = {
    "robustness": '''\
# Robustness of case C: how does the contour error spread over plant mismatch, friction and command
# offsets (the variation a real pair of servo packs has), at both feeds of Table I?
# The envelope plot shows median, 95th percentile and worst case per feed.
[run]
case = "C"
radius = 10
turns = 1

[grid]
"feed" = [600, 5000]

[random]
n = 500
seed = 1
"axes.x.emulator.mismatch_gain" = { uniform = [0.9, 1.1] }
"axes.y.emulator.mismatch_gain" = { uniform = [0.9, 1.1] }
"axes.x.emulator.mismatch_pole_factor" = { uniform = [0.99, 1.01] }
"axes.y.emulator.mismatch_pole_factor" = { uniform = [0.99, 1.01] }
"axes.x.emulator.static_friction_mm_s" = { normal = [1.0, 0.2] }
"axes.y.emulator.static_friction_mm_s" = { normal = [1.0, 0.2] }
"axes.x.emulator.velocity_command_offset_v" = { uniform = [-0.1, 0.1] }
"axes.y.emulator.velocity_command_offset_v" = { uniform = [-0.1, 0.1] }
''',
    "dob-cutoff": '''\
# The DOB low-pass (eq. 19): contour error and stability margin against its cutoff and order, case B
# at 5000 mm/min. The paper's cutoff is 500 rad/s = 79.577 Hz, order 5.
[run]
case = "B"
feed = 5000
radius = 30
turns = 1

[grid]
"design.dob.lpf_cutoff_hz" = [20.0, 40.0, 60.0, 79.577, 120.0, 160.0]
"design.dob.lpf_order" = [2, 3, 5, 7]
''',
    "dpf": '''\
# The optimal digital pre-filter (eqs. 5-13): order and optimisation band against preview and
# contour error, case C at 5000 mm/min.
[run]
case = "C"
feed = 5000
radius = 30
turns = 1

[grid]
"design.feedforward.dpf_order" = [4, 6, 8, 10, 14, 20]
"design.feedforward.dpf_band_hz" = [[0.0, 100.0], [0.0, 150.0], [0.0, 250.0]]
''',
}


def plant_variation_lines(machine) -> list[str]:
    """A sweep spec's [random] lines that vary every axis's plant about ``machine``'s values: velocity-loop
    gain and Coulomb and static friction +-10 %, the pole radii +-1 % (the studies in bench/studies use
    them on the twin)."""
    lines = []
    for a in machine.axes:
        e = a.emulation
        p = f"axes.{a.name}.emulator."
        lines += [f'"{p}mismatch_gain" = {{ uniform = [{0.9 * e.mismatch_gain:.6g}, {1.1 * e.mismatch_gain:.6g}] }}',
                  f'"{p}mismatch_pole_factor" = {{ uniform = [{0.99 * e.mismatch_pole_factor:.6g}, '
                  f'{1.01 * e.mismatch_pole_factor:.6g}] }}',
                  f'"{p}coulomb_friction_mm_s" = {{ uniform = [{0.9 * e.coulomb_friction_mm_s:.6g}, '
                  f'{1.1 * e.coulomb_friction_mm_s:.6g}] }}',
                  f'"{p}static_friction_mm_s" = {{ uniform = [{0.9 * e.static_friction_mm_s:.6g}, '
                  f'{1.1 * e.static_friction_mm_s:.6g}] }}']
    return lines
