"""The model flags of an SPH scene: which terms its kernels are compiled with."""
from __future__ import annotations

from .scene import EOSES, KERNELS, SPHScene


def model_flags(scene: SPHScene) -> dict[str, int]:
    """The -D options of a scene's kernels: its kernel function and EOS fixed at compile
    time, and the viscosity, delta-SPH and wall terms only where the scene uses them."""
    walls = scene.wall_layers > 0 and scene.tank_size[0] > 0
    return {"PARTICLES_COLLIDER": 0, "PARTICLES_SPH": 1,
            "PARTICLES_SPH_KERNEL": KERNELS[scene.kernel], "PARTICLES_SPH_EOS": EOSES[scene.eos],
            "PARTICLES_SPH_VISCOSITY": int(scene.visc_alpha > 0),
            "PARTICLES_SPH_DELTA": int(scene.density_mode == "continuity"
                                       and scene.delta_sph > 0),
            "PARTICLES_SPH_WALLS": int(walls),
            "PARTICLES_SPH_LAMINAR": int(scene.laminar_nu > 0),
            "PARTICLES_SPH_VERLET": int(scene.integrator == "verlet"),
            "PARTICLES_SPH_ACCUM64": int(scene.precision == "mixed"),
            "PARTICLES_SPH_FLOAT64": int(scene.precision == "float64"),
            "PARTICLES_SPH_PERIODIC": int(scene.periodic_z or bool(scene.periodic)),
            "PARTICLES_SPH_MOVING_WALLS": int(scene.wall_speed != 0),
            "PARTICLES_SPH_SHIFTING": int(scene.shifting > 0),
            "PARTICLES_SPH_TRANSPORT": int(scene.transport_pressure > 0)}


def check_flags(scene: SPHScene, defines: dict | None) -> dict[str, int]:
    """The flags resolved; refused where they would leave out a term the scene uses."""
    from ...backends.flags import resolve
    flags = resolve(defines)
    need = model_flags(scene)
    problems = []
    if not flags["PARTICLES_SPH"]:
        problems.append("PARTICLES_SPH=0 leaves the SPH kernels out")
    for name in ("PARTICLES_SPH_KERNEL", "PARTICLES_SPH_EOS"):
        if flags[name] >= 0 and flags[name] != need[name]:
            problems.append(f"{name}={flags[name]} but the scene needs {need[name]}")
    for name in ("PARTICLES_SPH_VISCOSITY", "PARTICLES_SPH_DELTA", "PARTICLES_SPH_WALLS",
                 "PARTICLES_SPH_LAMINAR", "PARTICLES_SPH_VERLET", "PARTICLES_SPH_PERIODIC",
                 "PARTICLES_SPH_MOVING_WALLS", "PARTICLES_SPH_SHIFTING",
                 "PARTICLES_SPH_TRANSPORT"):
        if need[name] and not flags[name]:
            problems.append(f"{name}=0 but the scene uses that term")
    if need["PARTICLES_SPH_ACCUM64"] and not flags["PARTICLES_SPH_ACCUM64"]:
        problems.append(f"PARTICLES_SPH_ACCUM64=0 but the scene's precision is "
                        f"{scene.precision!r}")
    if flags["PARTICLES_SPH_FLOAT64"] != need["PARTICLES_SPH_FLOAT64"]:  # the state's dtype
        problems.append(f"PARTICLES_SPH_FLOAT64={flags['PARTICLES_SPH_FLOAT64']} but the "
                        f"scene's precision is {scene.precision!r} (1 for 'float64' only)")
    if problems:
        raise ValueError(f"model flags do not fit scene {scene.name!r}: " + "; ".join(problems))
    return flags
