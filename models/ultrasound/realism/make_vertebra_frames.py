"""The pymust reference frames of the realism suite: ten vertebra cross-sections simulated from first principles.

``python -m models.ultrasound.realism.make_vertebra_frames`` writes ``vertebra_frames.npz`` beside this file
(``--indices 0 1 2`` makes only those frames into a part file, ``--merge`` joins the parts: two processes share the
work). For 10 seeded poses over spinous processes of the example phantom (:func:`reference_poses`) it:

1. **Scene.** Takes the physics model's own tissue at that pose (:meth:`PhysicsImager.scatterers`): per sample of
   its 0.25 mm × 0.125 mm line grid, the complex scatterer fixed in the tissue times the tissue's backscatter,
   structure and two-way transmission × attenuation (the table of :mod:`models.ultrasound.acoustics`: partial
   transmission into and behind bone, bone attenuation). A complex amplitude ``|a| e^{iφ}`` becomes one real point
   scatterer of amplitude ``|a|`` displaced in depth by ``φ/2π · λ/2`` (the same echo phase), at a random lateral
   place inside its cell. pymust's cost grows with the scatterer count (11–25 ms per scatterer and transmit on
   this loaded machine), so every ``SUBSAMPLE`` = (2, 4)-th sample is kept (0.5 mm × 0.5 mm, the detector's input
   pixel; × √8 in amplitude: the same mean power; spread in depth by whole half wavelengths, which keeps the
   phase), and samples whose mean level after TGC is 10 dB below the display floor (deep in or behind bone) are dropped.
2. **Bone.** The posterior bone surface in the plane (first bone entry of every line, joined across lines where it
   is continuous) is a dense line of point scatterers every 0.1 mm (< λ/2): amplitude = the pressure reflection
   coefficient bone/muscle at the surface's incidence angle (``reflection_coefficient``) × the two-way factor above
   it, 85 % as a smooth (coherent) surface and 15 % as a rough (random sign) share (the model's
   ``bone_roughness``). The specular angle dependence is left to pymust: a tilted line of scatterers sends its
   echo away from the aperture by itself. No multiple reflections (simus is single-scattering).
3. **Acquisition.** One plane-wave transmit (all 128 elements, 0°) of the model's ``LinearArray`` (the pitch,
   element width, 7.5 MHz, 60 % bandwidth of ``make_reference``), ``simus`` with ``ElementSplitting = 1`` (the
   elements are in their far field beyond 1.5 mm) and the spectrum down to −30 dB (``dBThresh``).
   A 128-line focused scan would cost 128 such transmits (≈ 15 h per frame here: one took 254–540 s), so one plane
   wave it is. Its lateral resolution is the receive aperture's (F# 2), about that of the focused model, but it has
   no transmit focus to keep off-axis echoes out (the frames show it: bone shadows fill in).
   Attenuation is in the scatterer amplitudes (at f₀, as the model has it), so pymust's own is off.
4. **Image.** ``rf2iq``, then ``dasmtx`` (receive F# 2) onto the detector's grid, 640 × 480 pixels at 0.125 mm of
   the probe's x–z (:class:`ProbeGeometry`); envelope ``|IQ|`` in units of the echo of a perfect plane reflector
   (calibrated once: a line of unit scatterers every 0.1 mm at the 25 mm focus through the same chain); the
   model's receive chain after that: electronic noise, TGC, log compression over 60 dB, white −6 dB, to uint8.

The truth of every frame (the spinous process's top in pixels, its half width) is the simulator's.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models.detector.data import is_visible
from models.phantom import build_phantom, parse_spec
from models.phantom.spec import EXAMPLE_SPEC
from models.ultrasound.acoustics import SPEED_OF_SOUND_M_S, TISSUES, LinearArray, reflection_coefficient
from models.ultrasound.frame import SP_VISIBLE_HALF_WIDTH_MM, SpinousTruth
from models.ultrasound.geometry import ProbeGeometry
from models.ultrasound.poses import probe_pose_pressed
from models.ultrasound.realism.make_reference import pymust_param
from models.ultrasound.simulator import UltrasoundConfig, UltrasoundSimulator

FRAMES_PATH = Path(__file__).with_name("vertebra_frames.npz")
N_FRAMES = 10
SEED = 13  # issue 13
FORCE_N = 9.0  # the scan's target force: full coupling
SUBSAMPLE = (2, 4)  # keep every 2nd line and every 4th sample: 0.5 mm × 0.5 mm, the detector's input pixel
BONE_STEP_MM = 0.1
CULL_DB = -10.0  # drop scatterers whose mean level after TGC is this far below the display floor
_CAL_STEP_MM = 0.1
_CAL_DEPTH_MM = 25.0
_ROWS_PER_CHUNK = 48  # dasmtx's sparse matrix per 48 rows (≈ 40 MB) rather than the whole frame


@dataclass(frozen=True)
class ReferencePose:
    index: int
    level: str
    T_patient_probe: np.ndarray
    force_n: float


@dataclass(frozen=True)
class Scene:
    """Point scatterers in the probe's x–z plane [mm] with real amplitudes (plane-reflector units × 1/G)."""

    x_mm: np.ndarray
    z_mm: np.ndarray
    amplitude: np.ndarray
    n_tissue: int
    n_bone: int


@dataclass(frozen=True)
class ReferenceFrame:
    image: np.ndarray  # (480, 640) uint8
    spinous: SpinousTruth
    visible: bool
    n_scatterers: int
    seconds: float


def example_simulator() -> UltrasoundSimulator:
    return UltrasoundSimulator(build_phantom(parse_spec(EXAMPLE_SPEC)), UltrasoundConfig(model="physics"))


def reference_poses(sim: UltrasoundSimulator, n: int = N_FRAMES, seed: int = SEED) -> list[ReferencePose]:
    """``n`` scan-like poses, each over a different spinous process (those the plane cuts ≥ 2 mm wide)."""
    phantom = sim.phantom
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5B]))
    order = rng.permutation(len(phantom.vertebrae))
    poses: list[ReferencePose] = []
    for k in order:
        v = phantom.vertebrae[int(k)]
        for _ in range(5):  # a few draws until the plane cuts the process
            y = float(v.sp_tip_mm[1] + rng.normal(0.0, 1.5))
            x_mid, _ = phantom.skin.midline_mm(np.array(y))
            offset = float(np.clip(rng.normal(0.0, 6.0), -15.0, 15.0))
            tilts = np.clip(rng.normal(0.0, 2.0, size=3), -5.0, 5.0)
            T = probe_pose_pressed(phantom, float(x_mid) + offset, y, FORCE_N, tilts)
            sp = sim.render(T, FORCE_N).spinous
            if sp is not None and sp.half_width_mm >= SP_VISIBLE_HALF_WIDTH_MM:
                poses.append(ReferencePose(len(poses), v.level, T, FORCE_N))
                break
        if len(poses) == n:
            return poses
    raise RuntimeError(f"only {len(poses)} of {n} poses cut a spinous process")


def scene(sim: UltrasoundSimulator, pose: ReferencePose, rng: np.random.Generator) -> Scene:
    """The model's scatterers and bone surface at ``pose`` as pymust point scatterers (see the module docstring)."""
    imager = sim.physics_imager
    medium, face = sim.ray_medium(pose.T_patient_probe, pose.force_n)
    lines = imager.scatterers(medium, face, pose.T_patient_probe[:3, 2])
    xs, zs = imager.line_x_mm, imager.sample_z_mm
    pitch, dz = float(xs[1] - xs[0]), float(zs[1] - zs[0])
    gain = _row_gain(sim, zs)
    floor = 10.0 ** ((sim.config.physics_parameters().white_db - sim.config.dynamic_range_db + CULL_DB) / 20.0)
    nx, nz = SUBSAMPLE
    amp = lines.amplitude[::nz, ::nx]
    keep = (lines.level[::nz, ::nx] * gain[::nz, None]) > floor
    rows, cols = np.nonzero(keep)
    a = amp[rows, cols]
    half_wavelength_mm = LinearArray().wavelength_mm / 2.0
    x = xs[::nx][cols] + rng.uniform(-0.5, 0.5, len(cols)) * nx * pitch
    # the phase as a depth shift, plus a whole number of half wavelengths (the same phase) to spread them in the cell
    steps = max(int(nz * dz / half_wavelength_mm), 1)
    z = zs[::nz][rows] + (np.angle(a) / (2.0 * np.pi) + rng.integers(0, steps, len(rows))) * half_wavelength_mm
    tissue_amp = np.abs(a) * np.sqrt(nx * nz) * pitch  # per unit lateral length: a line of them is a surface

    bx, bz, bamp = _bone_surface(medium, xs, zs, lines.two_way, rng)
    return Scene(
        np.concatenate([x, bx]),
        np.concatenate([z, bz]),
        np.concatenate([tissue_amp, bamp * BONE_STEP_MM]),
        len(x),
        len(bx),
    )


def _bone_surface(
    medium: Any, xs: np.ndarray, zs: np.ndarray, two_way: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``BONE_STEP_MM`` along the first bone entry of the lines, with their echo amplitude."""
    if medium.bone_in_mm.shape[0] == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    k = np.argmin(medium.bone_in_mm, axis=0)
    cols = np.arange(len(xs))
    t_in = medium.bone_in_mm[k, cols]
    cos = medium.bone_cos[k, cols]
    hit = np.isfinite(t_in) & (t_in < zs[-1]) & medium.coupled
    muscle, bone = TISSUES["muscle"], TISSUES["bone"]
    r = np.array(
        [
            reflection_coefficient(muscle.impedance_mrayl, bone.impedance_mrayl, muscle.speed_m_s, bone.speed_m_s, c)
            for c in cos
        ]
    )
    above = np.clip(np.searchsorted(zs, np.where(hit, t_in, 0.0)) - 1, 0, len(zs) - 1)
    echo = r * two_way[above, cols]
    px, pz, pa = [], [], []
    pitch = float(xs[1] - xs[0])
    for w in range(len(xs) - 1):
        # join two neighbouring lines where the surface is continuous (same bone, < 1 mm step)
        if hit[w] and hit[w + 1] and k[w] == k[w + 1] and abs(t_in[w + 1] - t_in[w]) < 1.0:
            n = max(round(pitch / BONE_STEP_MM), 1)
            u = np.arange(n) / n
            px.append(xs[w] + u * pitch)
            pz.append(t_in[w] + u * (t_in[w + 1] - t_in[w]))
            pa.append(echo[w] + u * (echo[w + 1] - echo[w]))
    if not px:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    x, z, a = np.concatenate(px), np.concatenate(pz), np.concatenate(pa)
    rough = 0.15  # the model's bone_roughness: diffuse share of a bone echo
    a = a * ((1.0 - rough) + rough * rng.standard_normal(len(a)))
    return x, z, a


def _row_gain(sim: UltrasoundSimulator, z_mm: np.ndarray) -> np.ndarray:
    """The model's TGC and gain as an amplitude factor per depth (``PhysicsImager.row_gain``)."""
    cfg = sim.config
    tgc_db = cfg.tgc_fraction * 2.0 * cfg.attenuation_db_per_cm_mhz * cfg.frequency_mhz * z_mm / 10.0
    return np.asarray(10.0 ** ((tgc_db + cfg.gain_db) / 20.0))


def _param() -> Any:
    param = pymust_param(LinearArray())
    param.radius = np.inf  # a linear array (pymust's Param leaves it unset)
    return param


def _options() -> Any:
    import pymust

    opt = pymust.utils.Options()
    opt.WaitBar = False
    opt.ElementSplitting = 1
    opt.dBThresh = -30.0  # the pulse-echo spectrum's band down to -30 dB (MUST's default -100 costs 1.3× more)
    return opt


def _beamform(x_mm: np.ndarray, z_mm: np.ndarray, amp: np.ndarray, X_mm: np.ndarray, Z_mm: np.ndarray) -> np.ndarray:
    """|IQ| of one plane-wave transmit over point scatterers, beamformed at the points (X, Z) [mm]."""
    import pymust

    param = _param()
    delays = np.zeros((1, param.Nelements))
    rf = pymust.simus(x_mm * 1e-3, z_mm * 1e-3, amp, delays, param, _options())[0]
    iq = pymust.rf2iq(rf, param)
    param.TXdelay = delays
    flat_iq = iq.flatten(order="F")
    out = np.empty(X_mm.shape, dtype=np.float32)
    rows = X_mm.shape[0] if X_mm.ndim == 2 else 1
    Xr, Zr, outr = X_mm.reshape(rows, -1), Z_mm.reshape(rows, -1), out.reshape(rows, -1)
    for r0 in range(0, rows, _ROWS_PER_CHUNK):
        sl = slice(r0, r0 + _ROWS_PER_CHUNK)
        M = pymust.dasmtx(iq, Xr[sl].ravel() * 1e-3, Zr[sl].ravel() * 1e-3, param)
        outr[sl] = np.abs(M @ flat_iq).reshape(Xr[sl].shape)
    return out


def plane_reflector_gain() -> float:
    """The envelope of a line of unit scatterers every ``_CAL_STEP_MM`` at the focus depth (a plane reflector)."""
    x = np.arange(-20.0, 20.0001, _CAL_STEP_MM)
    z = np.full_like(x, _CAL_DEPTH_MM)
    Z = _CAL_DEPTH_MM + np.arange(-0.5, 0.5001, 0.0125)
    env = _beamform(x, z, np.ones_like(x), np.zeros_like(Z), Z)
    return float(env.max())


def make_frame(sim: UltrasoundSimulator, pose: ReferencePose, gain_g: float) -> ReferenceFrame:
    """The pymust frame at ``pose``; ``gain_g`` from :func:`plane_reflector_gain`."""
    started = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence([SEED, pose.index]))
    sc = scene(sim, pose, rng)
    g = ProbeGeometry()
    rows, cols = np.arange(g.height_px), np.arange(g.width_px)
    Z, X = np.meshgrid(g.depth_of_row_mm(rows), g.lateral_mm(cols), indexing="ij")
    env = _beamform(sc.x_mm, sc.z_mm, sc.amplitude / _CAL_STEP_MM, X, Z) / gain_g
    image = display(sim, env, rng)
    model = sim.render(pose.T_patient_probe, pose.force_n)
    assert model.spinous is not None
    return ReferenceFrame(
        image, model.spinous, is_visible(model), sc.n_tissue + sc.n_bone, time.perf_counter() - started
    )


def display(sim: UltrasoundSimulator, env: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The model's receive chain on an envelope in plane-reflector units: noise, TGC, log compression to uint8."""
    p = sim.config.physics_parameters()
    noise = (rng.standard_normal(env.shape) + 1j * rng.standard_normal(env.shape)) * (
        10.0 ** (p.noise_db / 20.0) / np.sqrt(2.0)
    )
    env = np.abs(env + noise) * _row_gain(sim, ProbeGeometry().depth_of_row_mm(np.arange(env.shape[0])))[:, None]
    db = 20.0 * np.log10(np.maximum(env, 1e-12) / 10.0 ** (p.white_db / 20.0))
    return np.clip((db + p.dynamic_range_db) * (255.0 / p.dynamic_range_db), 0.0, 255.0).astype(np.uint8)


def _save(path: Path, poses: list[ReferencePose], frames: list[ReferenceFrame], gain_g: float) -> None:
    from importlib.metadata import version

    meta = {
        "generator": "models/ultrasound/realism/make_vertebra_frames.py",
        "pymust_version": version("pymust"),
        "phantom": "EXAMPLE_SPEC",
        "seed": SEED,
        "transmit": "one plane wave, 128 elements, 0 deg",
        "subsample": list(SUBSAMPLE),
        "plane_reflector_gain": gain_g,
        "speed_of_sound_m_s": SPEED_OF_SOUND_M_S,
    }
    np.savez_compressed(
        path,
        index=np.array([p.index for p in poses]),
        images=np.stack([f.image for f in frames]),
        T_patient_probe=np.stack([p.T_patient_probe for p in poses]),
        force_n=np.array([p.force_n for p in poses]),
        level=np.array([f.spinous.level for f in frames]),
        col_px=np.array([f.spinous.col_px for f in frames]),
        row_px=np.array([f.spinous.row_px for f in frames]),
        half_width_mm=np.array([f.spinous.half_width_mm for f in frames]),
        visible=np.array([f.visible for f in frames]),
        n_scatterers=np.array([f.n_scatterers for f in frames]),
        seconds=np.array([f.seconds for f in frames]),
        meta=np.array(json.dumps(meta)),
    )


def _merge(out: Path) -> None:
    parts = sorted(out.parent.glob(out.stem + ".part-*.npz"))
    loaded = [dict(np.load(p)) for p in parts]
    merged = {k: np.concatenate([d[k] for d in loaded]) for k in loaded[0] if k != "meta"}
    order = np.argsort(merged["index"])
    arrays: dict[str, Any] = {k: v[order] for k, v in merged.items()}
    arrays["meta"] = loaded[0]["meta"]
    np.savez_compressed(out, **arrays)
    for p in parts:
        p.unlink()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--indices", type=int, nargs="*", help="make only these frames, into a part file")
    parser.add_argument("--merge", action="store_true", help="join the part files into vertebra_frames.npz")
    args = parser.parse_args()
    if args.merge:
        _merge(FRAMES_PATH)
        return
    sim = example_simulator()
    poses = reference_poses(sim)
    if args.indices:
        poses = [poses[i] for i in args.indices]
    gain_g = plane_reflector_gain()
    frames = []
    for pose in poses:
        frames.append(make_frame(sim, pose, gain_g))
        print(
            json.dumps(
                {
                    "index": pose.index,
                    "level": pose.level,
                    "scatterers": frames[-1].n_scatterers,
                    "seconds": round(frames[-1].seconds, 1),
                }
            ),
            flush=True,
        )
    out = FRAMES_PATH if not args.indices else FRAMES_PATH.with_name(f"{FRAMES_PATH.stem}.part-{poses[0].index}.npz")
    _save(out, poses, frames, gain_g)


if __name__ == "__main__":
    main()
