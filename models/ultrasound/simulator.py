"""B-mode image formation from a probe pose in a phantom: ``UltrasoundSimulator(phantom).render(T, force)``.

Per frame, one ray per scanline (image column) leaves the probe face along probe +z:

1. **Coupling.** Where the ray meets the undeformed skin is found by fixed-point iteration on the height
   field. A scanline is coupled if the face is in the tissue or the gap is small enough for gel plus tissue
   that the contact force pushes against the face to fill (``gel_mm + conformity_mm_per_n · force``);
   uncoupled scanlines show only ring-down reverberation. Below ``full_coupling_force_n`` the whole image loses
   gain and gains near-field reverberation (poor contact), down to nothing at ``no_coupling_force_n``.
2. **Tissue.** Dermis (bright), subcutaneous fat (dark), the thoracolumbar fascia (a bright specular line), then
   muscle; each layer's echo level times speckle from a texture fixed in tissue coordinates
   (:mod:`models.ultrasound.speckle`), so the same pose gives the same image and nearby poses share speckle.
3. **Bone.** The ray is intersected in closed form with every bone ellipsoid near the image plane; the first
   hit is a bright band whose brightness follows the specular reflection of a smooth surface
   (``cos³`` of the incidence angle), and everything below it is acoustic shadow (bone reflects or absorbs
   nearly all of the energy).
4. **Attenuation, TGC, log compression.** Round-trip attenuation ``2·α·f·z`` (α = 0.5 dB/cm/MHz, 7.5 MHz),
   85 % of it given back by time-gain compensation, a small focal-zone gain; the image is formed in dB and
   mapped over a 60 dB dynamic range onto 0–255, above a noise floor fixed in the probe (electronic noise).

``UltrasoundConfig(model="physics")`` forms the image instead with the convolution model of
:mod:`models.ultrasound.physics` (impedances, partial transmission into and behind bone, multiples, a
depth-dependent PSF, speckle from tissue-fixed scatterers). The default stays ``"legacy"``: the shipped detector
was trained on legacy frames and the closed-loop figures depend on it; retraining on physics frames is a later step.

``render_scale`` < 1 forms the image at a coarser pixel and upsamples it bilinearly to 640 × 480 (the
benchmark reports which). The ground-truth spinous process in the plane is computed analytically from the
plane–ellipsoid cut (the top of the cross-section) and reported only if no other bone hides it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image

from models.errors import AcousticParameterError, PoseError
from models.phantom import Phantom
from models.ultrasound.acoustics import LinearArray, check_physics_parameters
from models.ultrasound.frame import SpinousTruth, UltrasoundFrame
from models.ultrasound.geometry import ProbeGeometry
from models.ultrasound.physics import PhysicsImager, PhysicsParameters, RayMedium
from models.ultrasound.scatterers import scatterer_field
from models.ultrasound.speckle import SpeckleTexture, speckle_texture

# Echo levels [dB re. white]; the display shows [-dynamic_range, 0].
_L_DERMIS = -16.0
_L_FAT = -36.0
_L_MUSCLE = -25.0
_FASCIA_DB = 15.0
_BONE_DB = -1.0
_NOISE_DB = -57.0
_SP_PARTS = ("sp_tip", "sp_shaft")
MODELS = ("legacy", "physics")


@dataclass(frozen=True)
class UltrasoundConfig:
    """Settings of the simulated scanner; defaults match the paper's 7.5 MHz, 6 cm, 640 × 480 probe."""

    render_scale: float = 1.0  # 1 = form the image at 0.125 mm; 0.5 = at 0.25 mm, then upsample
    frequency_mhz: float = 7.5
    attenuation_db_per_cm_mhz: float = 0.5
    tgc_fraction: float = 0.85
    dynamic_range_db: float = 60.0
    gain_db: float = 0.0
    speckle_seed: int = 0
    gel_mm: float = 0.5
    conformity_mm_per_n: float = 0.6
    no_coupling_force_n: float = 0.5
    full_coupling_force_n: float = 5.0
    # the image-formation model and the physics model's probe and receive chain (models.ultrasound.acoustics)
    model: str = "legacy"
    bandwidth_fraction: float = 0.60  # pulse-echo -6 dB fractional bandwidth
    focus_mm: float = 25.0  # transmit focus depth
    tx_elements: int = 32
    rx_f_number: float = 2.0
    side_lobe_db: float = -40.0  # far side-lobe clutter of strong echoes
    reverberation_db: float = -12.0  # the probe face's reflection (multiples)
    structure_db: float = 3.0  # coarse tissue structure on top of speckle; 0 = homogeneous tissue

    def __post_init__(self) -> None:
        if self.render_scale not in (0.25, 0.5, 1.0):
            raise ValueError(f"render_scale={self.render_scale} is not allowed; allowed: 1.0, 0.5, 0.25")
        if self.model not in MODELS:
            raise AcousticParameterError(f"model={self.model!r} is not a simulator model; allowed: {', '.join(MODELS)}")
        if not 0.0 <= self.structure_db <= 12.0:
            raise AcousticParameterError(f"structure_db={self.structure_db!r} is outside [0.0, 12.0]")
        self.check_physics(ProbeGeometry().depth_mm)

    def check_physics(self, depth_mm: float) -> None:
        """Raise ``AcousticParameterError`` for a parameter outside its physical range (image ``depth_mm`` deep)."""
        check_physics_parameters(
            frequency_mhz=self.frequency_mhz,
            bandwidth_fraction=self.bandwidth_fraction,
            attenuation_db_per_cm_mhz=self.attenuation_db_per_cm_mhz,
            focus_mm=self.focus_mm,
            depth_mm=depth_mm,
            tx_elements=self.tx_elements,
            rx_f_number=self.rx_f_number,
            dynamic_range_db=self.dynamic_range_db,
            tgc_fraction=self.tgc_fraction,
            side_lobe_db=self.side_lobe_db,
            reverberation_db=self.reverberation_db,
        )

    def physics_parameters(self) -> PhysicsParameters:
        array = LinearArray(
            frequency_mhz=self.frequency_mhz,
            bandwidth_fraction=self.bandwidth_fraction,
            tx_elements=self.tx_elements,
            focus_mm=self.focus_mm,
            rx_f_number=self.rx_f_number,
        )
        return PhysicsParameters(
            array=array,
            attenuation_db_per_cm_mhz=self.attenuation_db_per_cm_mhz,
            tgc_fraction=self.tgc_fraction,
            gain_db=self.gain_db,
            dynamic_range_db=self.dynamic_range_db,
            side_lobe_db=self.side_lobe_db,
            reverberation_db=self.reverberation_db,
            structure_db=self.structure_db,
        )


@dataclass(frozen=True)
class _Bones:
    centre: np.ndarray  # (K, 3) mm
    A: np.ndarray  # (K, 3, 3) 1/mm
    radius: np.ndarray  # (K,)
    level: tuple[str, ...]
    is_sp: np.ndarray  # (K,) bool


class UltrasoundSimulator:
    """The simulated probe for one phantom; build once, then ``render`` as often as needed (≈ 30 µs set-up
    per call is numpy, the rest is proportional to the pixel count)."""

    def __init__(self, phantom: Phantom, config: UltrasoundConfig | None = None, geometry: ProbeGeometry | None = None):
        self.phantom = phantom
        self.config = config or UltrasoundConfig()
        self.geometry = geometry or ProbeGeometry()
        cfg, g = self.config, self.geometry
        cfg.check_physics(g.depth_mm)
        bones = phantom.bones
        self._bones = _Bones(
            centre=np.array([b.centre_mm for b in bones]),
            A=np.array([b.A_per_mm for b in bones]),
            radius=np.array([b.radius_mm for b in bones]),
            level=tuple(b.level for b in bones),
            is_sp=np.array([b.part in _SP_PARTS for b in bones]),
        )
        self._texture: SpeckleTexture = speckle_texture(cfg.speckle_seed)
        # Each phantom gets its own stretch of the periodic texture.
        rng = np.random.default_rng(np.random.SeedSequence([phantom.spec.seed, 0x0FF5]))
        self._texture_shift = rng.integers(0, 1 << 20, size=3)

        self._w = round(g.width_px * cfg.render_scale)
        self._h = round(g.height_px * cfg.render_scale)
        self._pix_mm = g.pixel_mm / cfg.render_scale
        self._xs_mm = (np.arange(self._w) - (self._w - 1) / 2.0) * self._pix_mm
        self._zs_mm = (np.arange(self._h) + 0.5) * self._pix_mm
        alpha_db_mm = 2.0 * cfg.attenuation_db_per_cm_mhz * cfg.frequency_mhz / 10.0
        focus = 3.0 * np.exp(-(((self._zs_mm - 30.0) / 15.0) ** 2))
        self._row_gain_db = (cfg.gain_db - alpha_db_mm * (1.0 - cfg.tgc_fraction) * self._zs_mm + focus).astype(
            np.float32
        )
        noise_rng = np.random.default_rng(np.random.SeedSequence([cfg.speckle_seed, 0xE1EC]))
        self._noise_db = (_NOISE_DB + 4.0 * noise_rng.standard_normal((self._h, self._w))).astype(np.float32)
        rings = np.zeros(self._h, dtype=np.float32)
        for k in range(1, 9):
            rings += np.exp(-(((self._zs_mm - 1.6 * k) / 0.25) ** 2)).astype(np.float32) * (1.0 - k / 10.0)
        self._reverb_db = np.where(rings > 1e-3, -14.0 + 20.0 * np.log10(rings + 1e-6), -200.0).astype(np.float32)
        self._tex_rows = self._zs_mm[:, None]
        self._physics: PhysicsImager | None = None
        if cfg.model == "physics":
            # Lines every 0.25 mm (the lateral PSF is ≥ 0.4 mm wide), samples every pixel; upsampled to the image.
            self._physics = PhysicsImager(
                cfg.physics_parameters(),
                scatterer_field(cfg.speckle_seed),
                self._texture_shift,
                g.aperture_mm,
                g.depth_mm,
                line_pitch_mm=2.0 * g.pixel_mm / cfg.render_scale,
                sample_mm=g.pixel_mm / cfg.render_scale,
                output_shape=(g.height_px, g.width_px),
            )

    # ------------------------------------------------------------------ public
    def render(self, T_patient_probe: np.ndarray, contact_force_n: float) -> UltrasoundFrame:
        """The frame for the probe at ``T_patient_probe`` (4, 4) [m, frame P] pressing with ``contact_force_n``."""
        T = _checked_pose(T_patient_probe)
        R, origin = T[:3, :3], T[:3, 3] * 1000.0
        ex, ey, ez = R[:, 0], R[:, 1], R[:, 2]
        face = origin + self._xs_mm[:, None] * ex

        cfg = self.config
        force = max(float(contact_force_n), 0.0)
        t_skin = self._skin_entry_mm(face, ez)
        coupled = t_skin <= cfg.gel_mm + cfg.conformity_mm_per_n * force
        span = cfg.full_coupling_force_n - cfg.no_coupling_force_n
        u = float(np.clip((force - cfg.no_coupling_force_n) / span, 0.0, 1.0))
        force_factor = u * u * (3.0 - 2.0 * u)

        if self._physics is not None:
            return self._render_physics(T, force, force_factor)
        t_bone, cos_inc, sel, a, b, v = self._cast_bones(origin, ex, ey, ez)
        spinous = self._spinous(sel, a, b, v, t_bone)
        image = self._form_image(face, ez, t_skin, coupled, t_bone, cos_inc, force_factor)
        return UltrasoundFrame(
            image=image,
            geometry=self.geometry,
            T_patient_probe=T,
            contact_force_n=force,
            spinous=spinous,
            coupled_columns=np.repeat(coupled, self.geometry.width_px // self._w),
            force_factor=force_factor,
        )

    @property
    def physics_imager(self) -> PhysicsImager:
        """The physics model's imager (its scanline grid and scatterers), for outside simulators to image the same
        tissue (the pymust reference frames)."""
        if self._physics is None:
            raise AcousticParameterError("physics_imager needs UltrasoundConfig(model='physics')")
        return self._physics

    def ray_medium(self, T_patient_probe: np.ndarray, contact_force_n: float) -> tuple[RayMedium, np.ndarray]:
        """What the physics model's scanlines cross at this pose, and their origins (W, 3) [mm, P]."""
        medium, face, _ = self._ray_medium(_checked_pose(T_patient_probe), contact_force_n)
        return medium, face

    def _ray_medium(
        self, T: np.ndarray, contact_force_n: float
    ) -> tuple[RayMedium, np.ndarray, tuple[np.ndarray, ...] | None]:
        if self._physics is None:
            raise AcousticParameterError("ray_medium needs UltrasoundConfig(model='physics')")
        R, origin = T[:3, :3], T[:3, 3] * 1000.0
        ex, ey, ez = R[:, 0], R[:, 1], R[:, 2]
        xs = self._physics.line_x_mm
        face = origin + xs[:, None] * ex
        cfg = self.config
        t_skin = self._skin_entry_mm(face, ez)
        coupled = t_skin <= cfg.gel_mm + cfg.conformity_mm_per_n * max(float(contact_force_n), 0.0)
        cos_axis = max(abs(ez[2]), 0.2)
        fat = self.phantom.layers.fat_mm / cos_axis
        fascia = np.maximum(t_skin + fat, 0.4 * fat)
        t_in = np.full((0, len(xs)), np.inf)
        t_out, cos = t_in, t_in
        cast = _cast_all_bones(self._bones, self.geometry, origin, ex, ey, ez, xs)
        if cast is not None:
            t_in, t_out, cos = cast[0], cast[1], cast[2]
        medium = RayMedium(
            skin_mm=t_skin,
            dermis_mm=self.phantom.layers.dermis_mm,
            fascia_mm=fascia,
            bone_in_mm=t_in,
            bone_out_mm=t_out,
            bone_cos=cos,
            coupled=coupled,
            layer_cos=float(cos_axis),
        )
        return medium, face, cast

    def _render_physics(self, T: np.ndarray, force: float, force_factor: float) -> UltrasoundFrame:
        assert self._physics is not None
        ez = T[:3, 2]
        medium, face, cast = self._ray_medium(T, force)
        formed = self._physics.form(medium, face, ez, force_factor)
        xs = self._physics.line_x_mm
        spinous = None
        if cast is not None:
            t_first = np.min(cast[0], axis=0)
            spinous = self._spinous(cast[3], cast[4], cast[5], cast[6], t_first, float(xs[1] - xs[0]), len(xs))
        return UltrasoundFrame(
            image=formed.image,
            geometry=self.geometry,
            T_patient_probe=T,
            contact_force_n=force,
            spinous=spinous,
            coupled_columns=np.repeat(medium.coupled, self.geometry.width_px // len(xs)),
            force_factor=force_factor,
        )

    # ------------------------------------------------------------------ steps
    def _skin_entry_mm(self, face: np.ndarray, ez: np.ndarray) -> np.ndarray:
        """(W,) distance along each scanline from the face to the undeformed skin; < 0 = face inside tissue."""
        dz = min(ez[2], -0.2)  # the probe looks down into the back
        t = np.zeros(len(face))
        for _ in range(3):
            p = face + t[:, None] * ez
            above = self.phantom.skin.height_mm(p[:, 0], p[:, 1]) - p[:, 2]
            t = t + above / dz
        return t

    def _cast_bones(
        self, origin: np.ndarray, ex: np.ndarray, ey: np.ndarray, ez: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """First bone hit per scanline: depth t (W,) [mm, inf = none], |cos incidence| (W,), and the ray terms."""
        xs = self._xs_mm
        cast = _cast_all_bones(self._bones, self.geometry, origin, ex, ey, ez, xs)
        if cast is None:
            empty = np.empty((0, 3))
            return np.full(len(xs), np.inf), np.zeros(len(xs)), np.empty(0, dtype=np.intp), empty, empty, empty
        t_in, _, cos, sel, a, b, v = cast
        k = np.argmin(t_in, axis=0)  # the nearest bone of each scanline hides the others
        cols = np.arange(len(xs))
        return t_in[k, cols], cos[k, cols], sel, a, b, v

    def _spinous(
        self,
        sel: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        v: np.ndarray,
        t_bone: np.ndarray,
        pitch_mm: float | None = None,
        n_cols: int | None = None,
    ) -> SpinousTruth | None:
        """The visible spinous-process cut with the most superficial top, from the plane–ellipsoid conic.

        In plane coordinates s = (x, z) an ellipsoid term is ``|w0 + x w1 + z w2|² = 1``, a conic with centre
        ``m = -G⁻¹ g`` and level ``r = 1 - |w0|² + gᵀ G⁻¹ g`` (> 0 when the plane cuts it); its shallowest point is
        ``m - sqrt(r) G⁻¹ e_z / sqrt((G⁻¹)_zz)`` and its lateral half-width ``sqrt(r (G⁻¹)_xx)``. Shaft and tip of
        one process merge: the shallower top, the wider cut.
        """
        g = self.geometry
        pitch = self._pix_mm if pitch_mm is None else pitch_mm
        n = self._w if n_cols is None else n_cols
        cuts: dict[str, list[tuple[float, float, float]]] = {}  # level -> [(depth, lateral, half width)]
        for i, k in enumerate(sel):
            if not self._bones.is_sp[k]:
                continue
            w0, w1, w2 = a[i], b[i], v[i]
            G = np.array([[w1 @ w1, w1 @ w2], [w1 @ w2, w2 @ w2]])
            gv = np.array([w0 @ w1, w0 @ w2])
            Gi = np.linalg.inv(G)
            r = 1.0 - w0 @ w0 + gv @ Gi @ gv
            if r <= 0.0:
                continue
            top = -Gi @ gv - np.sqrt(r) * Gi[:, 1] / np.sqrt(Gi[1, 1])
            cuts.setdefault(self._bones.level[k], []).append(
                (float(top[1]), float(top[0]), float(np.sqrt(r * Gi[0, 0])))
            )
        found: SpinousTruth | None = None
        for level, parts in cuts.items():
            depth, lateral, _ = min(parts)
            half_width = max(p[2] for p in parts)
            col = lateral / g.pixel_mm + g.centre_col
            if not (0.0 <= col <= g.width_px - 1 and 0.0 <= depth <= g.depth_mm):
                continue
            c = min(max(round(lateral / pitch + (n - 1) / 2.0), 0), n - 1)
            if abs(t_bone[c] - depth) > 1.5:  # another bone lies above it
                continue
            if found is None or depth < found.depth_mm:
                found = SpinousTruth(level, depth / g.pixel_mm - 0.5, col, lateral, depth, half_width)
        return found

    def _form_image(
        self,
        face: np.ndarray,
        ez: np.ndarray,
        t_skin: np.ndarray,
        coupled: np.ndarray,
        t_bone: np.ndarray,
        cos_inc: np.ndarray,
        force_factor: float,
    ) -> np.ndarray:
        cfg, pix, H, W = self.config, self._pix_mm, self._h, self._w
        layers = self.phantom.layers
        cos_axis = max(abs(ez[2]), 0.2)
        fat = layers.fat_mm / cos_axis
        fascia = np.maximum(t_skin + fat, 0.4 * fat)  # the face compresses the fat it presses into

        D = self._tex_rows
        img = np.where(fascia[None, :] > D, np.float32(_L_FAT), np.float32(_L_MUSCLE))
        n_dermis = max(int(layers.dermis_mm / pix), 1)
        img[:n_dermis] = _L_DERMIS
        img += self._speckle_db(face, ez)

        cols = np.arange(W)
        fascia_row = np.round(fascia / pix - 0.5).astype(int)
        for off, amp in zip(range(-2, 3), (0.3, 0.75, 1.0, 0.75, 0.3), strict=True):
            rows = fascia_row + off
            ok = (rows >= 0) & (rows < H)
            img[rows[ok], cols[ok]] += _FASCIA_DB * amp

        hit = np.isfinite(t_bone)
        img = np.where(np.where(hit, t_bone, np.inf)[None, :] <= D, np.float32(-200.0), img)
        bone_row = np.where(hit, np.floor(t_bone / pix - 0.5), -1).astype(int) + 1
        # Specular + a little diffuse backscatter, smeared over the beam width (~0.6 mm) across scanlines.
        bone_db = _BONE_DB + 20.0 * np.log10(0.12 + 0.88 * _beam_smooth(cos_inc, 0.6 / pix) ** 2)
        band_px = max(round(1.4 / pix), 3)
        for j in range(band_px):
            rows = bone_row + j
            ok = hit & (rows >= 0) & (rows < H)
            img[rows[ok], cols[ok]] = bone_db[ok] - 12.0 * (j / band_px) ** 2
        img += self._row_gain_db[:, None]
        img += np.float32(-32.0 * (1.0 - force_factor))
        img[:, ~coupled] = -200.0
        np.maximum(img, self._noise_db, out=img)
        reverb = self._reverb_db[:, None] + np.float32(-8.0 * force_factor)
        reverb_cols = np.where(coupled, 1.0 - force_factor, 1.0)
        if np.any(reverb_cols > 0.05):
            np.maximum(img, reverb + np.float32(20.0) * np.log10(np.maximum(reverb_cols, 1e-3))[None, :], out=img)

        lo = -cfg.dynamic_range_db
        img -= np.float32(lo)
        img *= np.float32(255.0 / cfg.dynamic_range_db)
        np.clip(img, 0.0, 255.0, out=img)
        out = img.astype(np.uint8)
        if cfg.render_scale != 1.0:
            g = self.geometry
            out = np.asarray(Image.fromarray(out).resize((g.width_px, g.height_px), Image.Resampling.BILINEAR))
        return out

    def _speckle_db(self, face: np.ndarray, ez: np.ndarray) -> np.ndarray:
        """(H, W) speckle [dB] at every pixel's position in P (nearest voxel of the tissue-fixed texture)."""
        tex, shift = self._texture, self._texture_shift
        idx = []
        for axis in range(3):
            vox = tex.voxel_mm[axis]
            col_part = (np.floor(face[:, axis] / vox) + shift[axis]).astype(np.int32)
            row_part = np.floor(self._zs_mm * (ez[axis] / vox)).astype(np.int32)
            idx.append(row_part[:, None] + col_part[None, :])  # power-of-two wrap makes negatives fine
        return tex.lookup(idx[0], idx[1], idx[2])


def _cast_all_bones(
    bones: _Bones,
    geometry: ProbeGeometry,
    origin: np.ndarray,
    ex: np.ndarray,
    ey: np.ndarray,
    ez: np.ndarray,
    xs: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Entry, exit (K, W) [mm, inf = missed] and |cos incidence| at entry of every bone near the image plane.

    Bones are culled first by their bounding radius against the image plane's slab (|d·ey| ≤ radius) and the
    image's rectangle, so a phantom with many more bones (ribs) costs only the few near the plane. Also returns
    the culled indices and the ray terms (a, b, v) for the spinous-process truth.
    """
    d = bones.centre - origin
    half = geometry.aperture_mm / 2.0
    near = (
        (np.abs(d @ ey) <= bones.radius)
        & (np.abs(d @ ex) <= half + bones.radius)
        & (d @ ez >= -bones.radius)
        & (d @ ez <= geometry.depth_mm + bones.radius)
    )
    sel = np.flatnonzero(near)
    if sel.size == 0:
        return None
    Ak = bones.A[sel]
    a = np.einsum("kij,kj->ki", Ak, -d[sel])
    b = Ak @ ex
    v = Ak @ ez
    qa = np.einsum("ki,ki->k", v, v)[:, None]
    qb = np.einsum("ki,ki->k", a, v)[:, None] + np.einsum("ki,ki->k", b, v)[:, None] * xs
    qc = (
        np.einsum("ki,ki->k", a, a)[:, None]
        + 2.0 * np.einsum("ki,ki->k", a, b)[:, None] * xs
        + np.einsum("ki,ki->k", b, b)[:, None] * xs**2
        - 1.0
    )
    disc = qb * qb - qa * qc
    root = np.sqrt(np.maximum(disc, 0.0))
    t0 = (-qb - root) / qa
    t1 = (-qb + root) / qa
    hit = (disc > 0.0) & (t1 > 0.0)
    t_in = np.where(hit, np.maximum(t0, 0.0), np.inf)
    t_out = np.where(hit, t1, np.inf)
    th = np.where(hit, t_in, 0.0)
    u = a[:, None, :] + xs[None, :, None] * b[:, None, :] + th[:, :, None] * v[:, None, :]  # (K, W, 3)
    n = np.einsum("kji,kwj->kwi", Ak, u)
    cos = np.abs(n @ ez) / np.maximum(np.linalg.norm(n, axis=2), 1e-12)
    return t_in, t_out, np.where(hit, cos, 0.0), sel, a, b, v


def _beam_smooth(values: np.ndarray, sigma_px: float) -> np.ndarray:
    """Gaussian smoothing across scanlines (the lateral beam width)."""
    radius = max(int(3 * sigma_px), 1)
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / max(sigma_px, 1e-3)) ** 2)
    kernel /= kernel.sum()
    return np.convolve(np.pad(values, radius, mode="edge"), kernel, mode="valid")


def _checked_pose(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise PoseError(f"T_patient_probe must be a finite (4, 4) homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0.0:
        raise PoseError("T_patient_probe[:3, :3] must be a rotation (orthonormal, det +1)")
    if abs(T[:3, 3]).max() > 2.0:
        raise PoseError(
            f"T_patient_probe translation {T[:3, 3].round(3).tolist()} m is far outside the phantom (|t| <= 2 m)"
        )
    return T
