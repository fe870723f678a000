"""The physics image-formation model: a convolution (ray-based) simulator, as Bürger et al. 2013 describe.

Per scanline (one ray down probe +z, :class:`RayMedium` says what it crosses):

1. **Interfaces.** At each boundary (gel → skin → fat → fascia → muscle, and every bone entry and exit) the
   pressure reflection coefficient from the two impedances and the incidence angle
   (:func:`~models.ultrasound.acoustics.reflection_coefficient`) gives a specular echo; what passes on is
   ``1 − R²`` of the amplitude, both ways, so the beam goes **into and behind** bone with what is left (a thin
   cortex lets some through: soft shadows). A bone echo is specular × the share of the reflected beam that returns
   to the aperture, ``exp(−½ (2θ / θ_ap)²)`` with ``θ_ap = atan(1 / 2F#)`` (a smooth surface tilted by θ sends its
   echo off by 2θ), plus a rough-surface diffuse share ``ρ cos θ``.
2. **Scatterers.** Every sample's complex scatterer amplitude (fixed in tissue, :mod:`.scatterers`) times the
   tissue's backscatter, times the two-way transmission and attenuation so far (per-tissue dB/cm/MHz at f₀).
3. **Multiples.** The strongest echo of the line (bone, else fascia) reverberates between it and the probe face
   (``reverberation_db`` = the face's reflection): copies at 2d, 3d, … of amplitude ``A·(r_face·A)^(n−1)``; under
   bone, the cortex rings (comet tail): echoes every ``cortex·c₀/c_bone`` decaying by the inner reflections and the
   bone's attenuation.
4. **PSF.** The scatterer line is convolved with the axial pulse (IQ), echoes are placed with the analytic pulse at
   their exact depth, then every depth row is convolved across lines with that depth's two-way lateral kernel
   (:mod:`.beam`; its side lobes included); far side lobes add ``side_lobe_db`` of a 6 mm-wide smear of the strong
   echoes (clutter near bone).
5. **Receive.** Electronic noise (fixed in the probe), TGC (``tgc_fraction`` of the assumed soft-tissue
   attenuation), envelope ``|IQ|``, log compression over ``dynamic_range_db`` (white = ``white_db`` re. the echo of
   a perfect plane reflector).

The per-line march and the lateral convolution are numba kernels (compiled once, cached on disk).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from PIL import Image

from models.ultrasound.acoustics import SPEED_OF_SOUND_M_S, TISSUES, LinearArray
from models.ultrasound.beam import AxialPulse, LateralBeam, axial_pulse, lateral_beam
from models.ultrasound.scatterers import ScattererField

TISSUE_ORDER = ("gel", "skin", "fat", "fascia", "muscle", "bone")
GEL, SKIN, FAT, FASCIA, MUSCLE, BONE = range(6)


@dataclass(frozen=True)
class PhysicsParameters:
    """What the image formation needs beyond the probe (see ``UltrasoundConfig`` for the user-facing fields)."""

    array: LinearArray
    attenuation_db_per_cm_mhz: float  # the soft-tissue attenuation the TGC assumes
    tgc_fraction: float
    gain_db: float
    dynamic_range_db: float
    side_lobe_db: float
    reverberation_db: float
    structure_db: float  # coarse tissue structure on top of speckle (0 = homogeneous tissue)
    muscle_backscatter_db: float = -36.0  # muscle's speckle RMS re. a perfect plane reflector at the same depth
    white_db: float = -6.0  # display white re. the echo of a perfect plane reflector (TGC-compensated)
    noise_db: float = -90.0  # electronic noise RMS re. a perfect plane reflector, before TGC
    bone_roughness: float = 0.15  # diffuse share of a bone echo
    fascia_mm: float = 0.8
    cortex_mm: float = 1.0
    cancellous_reflection: float = 0.5  # cortex → cancellous bone, for the comet tail


@dataclass(frozen=True)
class RayMedium:
    """What every scanline crosses, as distances along the line from the probe face [mm].

    ``bone_in_mm``/``bone_out_mm`` (K, W) are the entry and exit of each candidate bone (inf = missed) and
    ``bone_cos`` (K, W) |cos| of the incidence angle at the entry. ``layer_cos`` is the beam's cos to the skin
    layers. ``points`` (P, 3) are extra point reflectors (x_mm, z_mm, amplitude) in the image plane (PSF tests).
    """

    skin_mm: np.ndarray  # (W,) face → skin; < 0 = face inside tissue
    dermis_mm: float
    fascia_mm: np.ndarray  # (W,) face → the fascia's top
    bone_in_mm: np.ndarray
    bone_out_mm: np.ndarray
    bone_cos: np.ndarray
    coupled: np.ndarray  # (W,) bool
    layer_cos: float = 1.0
    points: np.ndarray | None = None


@dataclass(frozen=True)
class PhysicsImage:
    """The formed image: ``envelope`` (H, W) float32 after TGC, before log compression (linear, same units as an
    echo of a perfect plane reflector); ``image`` uint8 at the output size."""

    envelope: np.ndarray
    image: np.ndarray
    line_x_mm: np.ndarray
    sample_z_mm: np.ndarray


@dataclass(frozen=True)
class ScattererLines:
    """Per sample (H, W) of the imager's grid, before any PSF and before TGC: ``amplitude`` the complex scatterer
    (speckle units of :meth:`PhysicsImager.form`), ``level`` its expected magnitude (the tissue's backscatter,
    structure and two-way losses) and ``two_way`` the two-way transmission × attenuation from the face."""

    amplitude: np.ndarray
    level: np.ndarray
    two_way: np.ndarray


class PhysicsImager:
    """Forms B-mode images on a grid of ``n_lines`` scanlines × ``n_samples`` depth samples, output resized."""

    def __init__(
        self,
        params: PhysicsParameters,
        field: ScattererField,
        texture_shift: np.ndarray,
        aperture_mm: float,
        depth_mm: float,
        line_pitch_mm: float,
        sample_mm: float,
        output_shape: tuple[int, int],
    ):
        self.params = params
        self.field = field
        self.shift = np.asarray(texture_shift, dtype=np.int64)
        self.n_lines = round(aperture_mm / line_pitch_mm)
        self.n_samples = round(depth_mm / sample_mm)
        self.line_x_mm = (np.arange(self.n_lines) - (self.n_lines - 1) / 2.0) * line_pitch_mm
        self.sample_z_mm = (np.arange(self.n_samples) + 0.5) * sample_mm
        self.sample_mm = sample_mm
        self.output_shape = output_shape
        a = params.array
        f = a.frequency_mhz
        pulse = axial_pulse(a)
        envelope = np.abs(pulse.pulse)
        fwhm_mm = float(np.count_nonzero(envelope >= 0.5 * envelope.max()) * pulse.step_mm)
        if sample_mm > 0.75 * fwhm_mm:
            # Samples coarser than 3/4 of the pulse width (render_scale < 1): each sample is its cell's mean, so an
            # echo between two samples does not flicker by up to -7 dB with its sub-sample position.
            n = max(round(sample_mm / pulse.step_mm), 1)
            pulse = AxialPulse(pulse.offsets_mm, np.convolve(pulse.pulse, np.ones(n) / n, mode="same"))
        self.pulse = pulse
        support = float(np.max(np.abs(self.pulse.offsets_mm[np.abs(self.pulse.pulse) > 0.02])))
        n_ax = max(math.ceil(support / sample_mm), 1)
        kernel = self.pulse.at(np.arange(-n_ax, n_ax + 1) * sample_mm)
        while len(kernel) > 3 and kernel[0] == 0.0 and kernel[-1] == 0.0:
            kernel = kernel[1:-1]
        self.axial_kernel = kernel.astype(np.float32)
        self.pulse_support_mm = support

        beam: LateralBeam = lateral_beam(a, line_pitch_mm, depth_mm + 1.0, half_width_mm=1.5)
        rows = np.clip(np.rint(self.sample_z_mm / (beam.depths_mm[1] - beam.depths_mm[0])).astype(int) - 1, 0, None)
        rows = np.minimum(rows, len(beam.depths_mm) - 1)
        self.lateral_kernel = np.ascontiguousarray(beam.kernel[rows])  # (H, J)
        focus_row = int(np.argmin(np.abs(beam.depths_mm - a.focus_mm)))
        # Speckle: per-sample amplitudes scaled so the mean power after both convolutions is the backscatter at focus.
        self.speckle_scale = float(1.0 / math.sqrt(float(np.sum(self.axial_kernel**2)) * float(beam.power[focus_row])))

        speeds = np.array([TISSUES[t].speed_m_s for t in TISSUE_ORDER])
        self.impedance = np.array([TISSUES[t].impedance_mrayl for t in TISSUE_ORDER])
        self.speed = speeds
        att_db_sample = np.array([TISSUES[t].attenuation_db_cm_mhz for t in TISSUE_ORDER]) * f * sample_mm / 10.0
        self.att_step = 10.0 ** (-2.0 * att_db_sample / 20.0)  # two-way amplitude factor per sample
        muscle_amp = 10.0 ** (params.muscle_backscatter_db / 20.0)
        self.backscatter = np.array([muscle_amp * 10.0 ** (TISSUES[t].backscatter_db / 20.0) for t in TISSUE_ORDER])
        self.theta_ap = math.atan(1.0 / (2.0 * a.rx_f_number))
        bone, muscle = TISSUES["bone"], TISSUES["muscle"]
        r_bm = abs(bone.impedance_mrayl - muscle.impedance_mrayl) / (bone.impedance_mrayl + muscle.impedance_mrayl)
        cortex_loss = 10.0 ** (-2.0 * bone.attenuation_db_cm_mhz * f * params.cortex_mm / 10.0 / 20.0)
        self.comet_ratio = params.cancellous_reflection * r_bm * cortex_loss
        self.comet_step_mm = params.cortex_mm * SPEED_OF_SOUND_M_S / bone.speed_m_s
        self.r_face = 10.0 ** (params.reverberation_db / 20.0)

        tgc_db = params.tgc_fraction * 2.0 * params.attenuation_db_per_cm_mhz * f * self.sample_z_mm / 10.0
        self.row_gain = (10.0 ** ((tgc_db + params.gain_db) / 20.0)).astype(np.float32)
        noise_rng = np.random.default_rng(np.random.SeedSequence([int(self.shift[0]), 0xE1EC]))
        noise = noise_rng.standard_normal((2, self.n_samples, self.n_lines)).astype(np.float32)
        self.noise = (noise[0] + 1j * noise[1]).astype(np.complex64) * np.float32(
            10.0 ** (params.noise_db / 20.0) / math.sqrt(2.0)
        )
        self.ref_amp = muscle_amp * 10.0 ** (TISSUES["muscle"].backscatter_db / 20.0) * math.sqrt(math.pi) / 2.0
        self.clutter_amp = 10.0 ** (params.side_lobe_db / 20.0)
        self.clutter_lines = max(round(6.0 / line_pitch_mm), 3)
        # The coarse tissue structure as an amplitude factor (None of it: homogeneous tissue).
        self.structure_amp = (10.0 ** (params.structure_db * field.structure / 20.0)).astype(np.float32)
        # Per depth row, the taps that matter (|k| > 2 % of the peak): the kernel narrows in the focal zone.
        mag = np.abs(self.lateral_kernel)
        centre = mag.shape[1] // 2
        keep = mag > 0.02 * mag.max(axis=1, keepdims=True)
        offsets = np.abs(np.arange(mag.shape[1]) - centre)[None, :]
        self.lateral_half = np.max(np.where(keep, offsets, 0), axis=1).astype(np.int64)
        if not np.allclose(self.lateral_kernel, self.lateral_kernel[:, ::-1], atol=1e-6):
            raise AssertionError("the lateral kernel must be symmetric (the convolution folds it)")
        self.kernel_re = np.ascontiguousarray(self.lateral_kernel.real, dtype=np.float32)
        self.kernel_im = np.ascontiguousarray(self.lateral_kernel.imag, dtype=np.float32)
        rings = np.zeros(self.n_samples, dtype=np.float32)
        for k in range(1, 9):
            rings += np.exp(-(((self.sample_z_mm - 1.6 * k) / 0.12) ** 2)).astype(np.float32) * (0.6**k)
        self.rings = rings

    def form(self, medium: RayMedium, face_mm: np.ndarray, ez: np.ndarray, force_factor: float = 1.0) -> PhysicsImage:
        """The image of ``medium``; ``face_mm`` (W, 3) are the lines' origins in P and ``ez`` the beam direction."""
        p = self.params
        points = medium.points if medium.points is not None else np.zeros((0, 3))
        iq, strong = self._march(
            medium,
            face_mm,
            ez,
            amplitude=self.field.amplitude,
            backscatter=self.backscatter,
            structure=self.structure_amp,
            axial_kernel=self.axial_kernel,
            pulse=self.pulse.pulse,
            points=points,
        )
        gain = float(10.0 ** (-32.0 * (1.0 - force_factor) / 20.0))
        env = _lateral_envelope(
            iq,
            self.kernel_re,
            self.kernel_im,
            self.lateral_half,
            strong,
            np.float32(self.clutter_amp),
            self.clutter_lines // 2,
            self.noise,
            self.row_gain,
            np.float32(gain),
        )
        ring_cols = np.where(medium.coupled, 1.0 - force_factor, 1.0).astype(np.float32)
        if np.any(ring_cols > 0.05):
            # Ring-down of the face (lens reverberation) where the contact is poor: 14 dB below white and decaying.
            ring = (self.rings[:, None] * ring_cols[None, :]) * np.float32(10.0 ** ((p.white_db - 14.0) / 20.0))
            np.maximum(env, ring, out=env)
        return PhysicsImage(env, self._display(env), self.line_x_mm, self.sample_z_mm)

    def scatterers(self, medium: RayMedium, face_mm: np.ndarray, ez: np.ndarray) -> ScattererLines:
        """The scatterers every sample of ``medium`` holds before any PSF (step 2 of the module docstring).

        The same march as :meth:`form` with a one-tap axial kernel and a silent pulse (no echoes placed): what is
        left per sample is its scatterer amplitude × backscatter × structure × two-way transmission and
        attenuation. Run a second and third time with unit scatterers (and unit backscatter and structure) it gives
        each sample's mean level and the medium's two-way factor alone. For an outside simulator (the pymust
        reference frames) to image the same tissue; :meth:`form` does not use it.
        """
        ones = np.ones_like(self.field.amplitude)
        unit_structure = np.ones_like(self.structure_amp)
        unit_backscatter = np.ones_like(self.backscatter)
        out = []
        for amplitude, backscatter, structure in (
            (self.field.amplitude, self.backscatter, self.structure_amp),
            (ones, self.backscatter, self.structure_amp),
            (ones, unit_backscatter, unit_structure),
        ):
            line, _ = self._march(
                medium,
                face_mm,
                ez,
                amplitude=amplitude,
                backscatter=backscatter,
                structure=structure,
                axial_kernel=np.ones(1, dtype=np.float32),
                pulse=np.zeros_like(self.pulse.pulse),
                points=np.zeros((0, 3)),
            )
            out.append(line)
        return ScattererLines(out[0], np.abs(out[1]), np.abs(out[2]) / np.float32(self.speckle_scale))

    def _march(
        self,
        medium: RayMedium,
        face_mm: np.ndarray,
        ez: np.ndarray,
        *,
        amplitude: np.ndarray,
        backscatter: np.ndarray,
        structure: np.ndarray,
        axial_kernel: np.ndarray,
        pulse: np.ndarray,
        points: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One march of every line through ``medium`` (the kernel ``_form_lines``) with the given scatterers,
        backscatter, structure, axial kernel, pulse and point reflectors; the rest is the simulator's own."""
        p = self.params
        return _form_lines(
            self.sample_z_mm,
            np.ascontiguousarray(face_mm, dtype=np.float64),
            np.asarray(ez, dtype=np.float64),
            np.asarray(medium.skin_mm, dtype=np.float64),
            float(medium.dermis_mm),
            np.asarray(medium.fascia_mm, dtype=np.float64),
            float(p.fascia_mm),
            np.ascontiguousarray(medium.bone_in_mm, dtype=np.float64),
            np.ascontiguousarray(medium.bone_out_mm, dtype=np.float64),
            np.ascontiguousarray(medium.bone_cos, dtype=np.float64),
            np.asarray(medium.coupled, dtype=np.bool_),
            float(medium.layer_cos),
            self.impedance,
            self.speed,
            self.att_step,
            backscatter,
            amplitude,
            np.array(self.field.shape_log2, dtype=np.int64),
            np.array(self.field.coarse_shape_log2, dtype=np.int64),
            np.array(self.field.voxel_mm),
            np.array(self.field.coarse_voxel_mm),
            self.shift,
            structure,
            axial_kernel,
            self.speckle_scale,
            pulse,
            float(self.pulse.offsets_mm[0]),
            self.pulse.step_mm,
            self.pulse_support_mm,
            self.theta_ap,
            float(p.bone_roughness),
            self.r_face,
            self.comet_ratio,
            self.comet_step_mm,
            np.ascontiguousarray(points, dtype=np.float64),
            self.line_x_mm,
        )

    def _display(self, env: np.ndarray) -> np.ndarray:
        p = self.params
        white = 10.0 ** (p.white_db / 20.0)
        db = 20.0 * np.log10(np.maximum(env, np.float32(1e-12)) / np.float32(white))
        img = np.clip((db + p.dynamic_range_db) * (255.0 / p.dynamic_range_db), 0.0, 255.0).astype(np.uint8)
        h, w = self.output_shape
        if img.shape != (h, w):
            img = np.asarray(Image.fromarray(img).resize((w, h), Image.Resampling.BILINEAR))
        return img


@numba.njit(cache=True)
def _reflection(z1: float, z2: float, c1: float, c2: float, cos_i: float) -> float:
    cos_i = min(max(cos_i, 0.0), 1.0)
    sin_t = c2 / c1 * math.sqrt(max(1.0 - cos_i * cos_i, 0.0))
    if sin_t >= 1.0:
        return 1.0
    cos_t = math.sqrt(1.0 - sin_t * sin_t)
    return abs((z2 * cos_i - z1 * cos_t) / (z2 * cos_i + z1 * cos_t))


@numba.njit(cache=True)
def _layer_at(z: float, skin: float, dermis_end: float, fascia_top: float, fascia_end: float) -> int:
    if z < skin:
        return GEL
    if z < dermis_end:
        return SKIN
    if z < fascia_top:
        return FAT
    if z < fascia_end:
        return FASCIA
    return MUSCLE


@numba.njit(cache=True)
def _pulse_at(pulse, z0, step, dz):  # type: ignore[no-untyped-def]
    """The tabulated axial pulse at a depth offset (linear interpolation, 0 outside)."""
    u = (dz - z0) / step
    i = math.floor(u)
    if i < 0 or i >= pulse.shape[0] - 1:
        return 0.0
    t = u - i
    return pulse[i] * (1.0 - t) + pulse[i + 1] * t


@numba.njit(cache=True)
def _tissue_at(z, starts, ends, m, skin, dermis_end, fascia_top, fascia_end):  # type: ignore[no-untyped-def]
    for i in range(m):
        if starts[i] <= z < ends[i]:
            return BONE
    return _layer_at(z, skin, dermis_end, fascia_top, fascia_end)


@numba.njit(cache=True)
def _form_lines(  # type: ignore[no-untyped-def]  # a numba kernel takes its arrays flat
    zs,
    face,
    ez,
    skin_mm,
    dermis_mm,
    fascia_mm,
    fascia_thk,
    bone_in,
    bone_out,
    bone_cos,
    coupled,
    layer_cos,
    impedance,
    speed,
    att_step,
    backscatter,
    amp_field,
    shape_log2,
    coarse_log2,
    voxel,
    coarse_voxel,
    shift,
    structure_amp,
    axial_kernel,
    speckle_scale,
    pulse,
    pulse_z0,
    pulse_step,
    span,
    theta_ap,
    roughness,
    r_face,
    comet_ratio,
    comet_step,
    points,
    line_x,
):
    H = zs.shape[0]
    W = face.shape[0]
    K = bone_in.shape[0]
    inv_voxel = 1.0 / voxel
    inv_coarse = 1.0 / coarse_voxel
    dz = zs[1] - zs[0] if H > 1 else 1.0
    iq = np.zeros((H, W), dtype=np.complex64)
    strong = np.zeros((H, W), dtype=np.float32)
    line = np.zeros(H, dtype=np.complex64)
    n_ax = axial_kernel.shape[0] // 2
    lx, ly, lz = shape_log2[0], shape_log2[1], shape_log2[2]
    cx, cy, cz = coarse_log2[0], coarse_log2[1], coarse_log2[2]
    max_dep = 8 + 4 * K + 16
    dep_z = np.zeros(max_dep)
    dep_a = np.zeros(max_dep)
    dep_strong = np.zeros(max_dep, dtype=np.bool_)
    ev_z = np.zeros(4 + 2 * K)
    ev_cos = np.zeros(4 + 2 * K)
    starts = np.zeros(K)
    ends = np.zeros(K)
    coss = np.zeros(K)
    for w in range(W):
        if not coupled[w]:
            continue
        skin = skin_mm[w]
        dermis_end = skin + dermis_mm
        fascia_top = max(fascia_mm[w], dermis_end)
        fascia_end = fascia_top + fascia_thk
        # merged bone intervals along this line
        nb = 0
        for k in range(K):
            if bone_in[k, w] < 1e30 and bone_out[k, w] > 0.0:
                starts[nb] = max(bone_in[k, w], 0.0)
                ends[nb] = bone_out[k, w]
                coss[nb] = bone_cos[k, w]
                nb += 1
        for i in range(1, nb):  # insertion sort by entry
            j = i
            while j > 0 and starts[j - 1] > starts[j]:
                starts[j - 1], starts[j] = starts[j], starts[j - 1]
                ends[j - 1], ends[j] = ends[j], ends[j - 1]
                coss[j - 1], coss[j] = coss[j], coss[j - 1]
                j -= 1
        m = 0
        for i in range(nb):
            if m > 0 and starts[i] <= ends[m - 1]:
                ends[m - 1] = max(ends[m - 1], ends[i])
            else:
                starts[m] = starts[i]
                ends[m] = ends[i]
                coss[m] = coss[i]
                m += 1
        # events: layer boundaries and bone entries/exits, sorted
        ne = 0
        for zb in (skin, dermis_end, fascia_top, fascia_end):
            ev_z[ne] = zb
            ev_cos[ne] = layer_cos
            ne += 1
        for i in range(m):
            ev_z[ne] = starts[i]
            ev_cos[ne] = coss[i]
            ne += 1
            ev_z[ne] = ends[i]
            ev_cos[ne] = coss[i]
            ne += 1
        for i in range(1, ne):
            j = i
            while j > 0 and ev_z[j - 1] > ev_z[j]:
                ev_z[j - 1], ev_z[j] = ev_z[j], ev_z[j - 1]
                ev_cos[j - 1], ev_cos[j] = ev_cos[j], ev_cos[j - 1]
                j -= 1

        cur = _tissue_at(0.0, starts, ends, m, skin, dermis_end, fascia_top, fascia_end)
        trans = 1.0  # two-way amplitude transmission so far
        att = 1.0  # two-way attenuation so far
        nd = 0
        best_a = 0.0
        best_z = 0.0
        p = 0
        while p < ne and ev_z[p] <= 0.0:
            p += 1
        for i in range(H):
            z = zs[i]
            while p < ne and ev_z[p] <= z:
                zb = ev_z[p]
                new = _tissue_at(zb + 1e-9, starts, ends, m, skin, dermis_end, fascia_top, fascia_end)
                if new != cur:
                    c = ev_cos[p]
                    r = _reflection(impedance[cur], impedance[new], speed[cur], speed[new], c)
                    a = r * trans * att
                    if new == BONE or cur == BONE:
                        theta = math.acos(min(max(c, 0.0), 1.0))
                        a *= (1.0 - roughness) * math.exp(-0.5 * (2.0 * theta / theta_ap) ** 2) + roughness * c
                    if nd < max_dep:
                        dep_z[nd] = zb
                        dep_a[nd] = a
                        dep_strong[nd] = new in (BONE, FASCIA)
                        nd += 1
                    if new == BONE and cur != BONE:
                        tail = a
                        for q in range(1, 5):
                            tail *= comet_ratio
                            if nd < max_dep:
                                dep_z[nd] = zb + q * comet_step
                                dep_a[nd] = tail
                                dep_strong[nd] = True
                                nd += 1
                    if a > best_a and (new in (BONE, FASCIA)):
                        best_a = a
                        best_z = zb
                    trans *= 1.0 - r * r
                    cur = new
                p += 1
            att *= att_step[cur]
            # scatterer of this sample, fixed in tissue
            px = face[w, 0] + z * ez[0]
            py = face[w, 1] + z * ez[1]
            pz = face[w, 2] + z * ez[2]
            ix = (math.floor(px * inv_voxel[0]) + shift[0]) & ((1 << lx) - 1)
            iy = (math.floor(py * inv_voxel[1]) + shift[1]) & ((1 << ly) - 1)
            iz = (math.floor(pz * inv_voxel[2]) + shift[2]) & ((1 << lz) - 1)
            s = amp_field[(ix << (ly + lz)) | (iy << lz) | iz]
            bs = backscatter[cur] * trans * att * speckle_scale
            if cur != GEL:
                jx = (math.floor(px * inv_coarse[0]) + shift[0]) & ((1 << cx) - 1)
                jy = (math.floor(py * inv_coarse[1]) + shift[1]) & ((1 << cy) - 1)
                jz = (math.floor(pz * inv_coarse[2]) + shift[2]) & ((1 << cz) - 1)
                bs *= structure_amp[(jx << (cy + cz)) | (jy << cz) | jz]
            line[i] = s * bs
        # reverberation between the strongest reflector and the face
        if best_a > 0.0:
            amp = best_a
            for q in range(2, 5):
                amp *= r_face * best_a
                if q * best_z < zs[H - 1] and nd < max_dep:
                    dep_z[nd] = q * best_z
                    dep_a[nd] = amp
                    dep_strong[nd] = False
                    nd += 1
        # axial PSF: convolve the scatterers, place the echoes with the analytic pulse
        for i in range(H):  # the pulse is symmetric: k_j (x_{i-j} + x_{i+j})
            acc = axial_kernel[n_ax] * line[i]
            for j in range(1, n_ax + 1):
                pair = 0.0j
                if i - j >= 0:
                    pair += line[i - j]
                if i + j < H:
                    pair += line[i + j]
                acc += axial_kernel[n_ax + j] * pair
            iq[i, w] = acc
        # Echoes are placed in phase across lines: how much of a tilted surface's echo returns is the acceptance
        # factor above (a per-line carrier phase would cancel it a second time in the lateral sum).
        for d in range(nd):
            zd = dep_z[d]
            lo = max(math.floor((zd - span - zs[0]) / dz), 0)
            hi = min(math.ceil((zd + span - zs[0]) / dz) + 1, H)
            for i in range(lo, hi):
                e = dep_a[d] * _pulse_at(pulse, pulse_z0, pulse_step, zs[i] - zd)
                iq[i, w] += e
                if dep_strong[d]:
                    strong[i, w] += e
    # point reflectors (PSF tests): on their nearest line
    pitch = line_x[1] - line_x[0] if W > 1 else 1.0
    for q in range(points.shape[0]):
        w = round((points[q, 0] - line_x[0]) / pitch)
        if 0 <= w < W:
            zd = points[q, 1]
            for i in range(H):
                iq[i, w] += points[q, 2] * _pulse_at(pulse, pulse_z0, pulse_step, zs[i] - zd)
    return iq, strong


@numba.njit(cache=True, fastmath=True)
def _lateral_envelope(  # type: ignore[no-untyped-def]
    iq, kernel_re, kernel_im, kernel_half, strong, clutter_amp, clutter_half, noise, row_gain, gain
):
    """|IQ| after the lateral PSF, side-lobe clutter, noise and TGC, per sample.

    ``Σ_j kernel[i, j] · iq[i, w + j]`` (j within the row's ``kernel_half``) convolves each depth row with its own
    lateral kernel; the clutter is ``clutter_amp`` × the strong echoes' box mean over ``2·clutter_half + 1`` lines,
    with the local echo's phase.
    """
    H, W = iq.shape
    centre = kernel_re.shape[1] // 2
    env = np.empty((H, W), dtype=np.float32)
    box = np.zeros(W + 1, dtype=np.float32)
    re = np.empty(W, dtype=np.float32)
    im = np.empty(W, dtype=np.float32)
    norm = np.float32(1.0 / (2 * clutter_half + 1))
    for i in range(H):
        any_strong = False
        for w in range(W):
            box[w + 1] = box[w] + strong[i, w]
            if strong[i, w] > 0.0:
                any_strong = True
            re[w] = iq[i, w].real
            im[w] = iq[i, w].imag
        g = row_gain[i] * gain
        half = kernel_half[i]
        for w in range(W):
            # The kernel is symmetric about the line (the aperture is): k_j (x_{w-j} + x_{w+j}).
            ar = kernel_re[i, centre] * re[w] - kernel_im[i, centre] * im[w]
            ai = kernel_re[i, centre] * im[w] + kernel_im[i, centre] * re[w]
            for j in range(1, half + 1):
                xr = np.float32(0.0)
                xi = np.float32(0.0)
                if w - j >= 0:
                    xr += re[w - j]
                    xi += im[w - j]
                if w + j < W:
                    xr += re[w + j]
                    xi += im[w + j]
                kr = kernel_re[i, centre + j]
                ki = kernel_im[i, centre + j]
                ar += kr * xr - ki * xi
                ai += kr * xi + ki * xr
            if any_strong and clutter_amp > 0.0:
                a = max(w - clutter_half, 0)
                b = min(w + clutter_half + 1, W)
                smear = (box[b] - box[a]) * norm
                mag = math.sqrt(ar * ar + ai * ai)
                if smear > 0.0 and mag > 0.0:
                    f = clutter_amp * smear / mag
                    ar += f * ar
                    ai += f * ai
            ar += noise[i, w].real
            ai += noise[i, w].imag
            env[i, w] = math.sqrt(ar * ar + ai * ai) * g
    return env
