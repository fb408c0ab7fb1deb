"""A top-down pinhole depth camera, ray-cast against the cloth meshes with Warp.

The camera sits at ``(target_x, target_y, height)`` and looks straight down (-z) at the table.
Image orientation: the picture is the garment seen from above, +x to the right (column index
grows with x) and +y up (row 0 is the +y edge of the view). Pixel ``(row, col)`` has its centre
at the continuous pixel coordinates ``(u, v) = (col + 0.5, row + 0.5)``; rays are cast through
pixel centres. Depth is measured along the optical axis: ``depth = height - z``.

Each observation also says which mesh vertex every sampled point traces to and which vertices
the camera sees, so self-play data can label observed points with template coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

__all__ = ["CameraConfig", "Observation", "TopDownCamera"]

_MAX_T = 1.0e6  # ray length limit, metres


@dataclass(frozen=True)
class CameraConfig:
    """Settings of a :class:`TopDownCamera`.

    Attributes:
        height: camera height above the table plane z = 0, metres; it looks straight down.
        target: (x, y) where the optical axis meets the table, metres.
        fov_deg: full field of view of the square image, degrees.
        resolution: image width and height, pixels.
        depth_noise_std: standard deviation of Gaussian noise added to the depth of each cloth
            pixel (and so to each observed point, along its ray), metres.
        drop_fraction: fraction of the sampled points dropped at random, in [0, 1).
        visibility_tolerance: cloth this close (metres, along the ray) in front of a vertex does
            not hide it; see :attr:`Observation.visible`.
    """

    height: float = 2.5
    target: tuple[float, float] = (0.0, 0.0)
    fov_deg: float = 45.0
    resolution: int = 720
    depth_noise_std: float = 0.0
    drop_fraction: float = 0.0
    visibility_tolerance: float = 0.002

    def __post_init__(self) -> None:
        _check_range("height", self.height, 0.0, math.inf, "(0, inf) m", low_open=True)
        target = tuple(self.target) if np.ndim(self.target) == 1 else ()
        if len(target) != 2 or not all(_is_finite_number(t) for t in target):
            raise ValueError(f"target must be two finite numbers (x, y) in m, got {self.target!r}")
        object.__setattr__(self, "target", (float(target[0]), float(target[1])))
        _check_range(
            "fov_deg", self.fov_deg, 0.0, 180.0, "(0, 180) degrees", low_open=True, high_open=True
        )
        if not isinstance(self.resolution, int | np.integer) or not 1 <= self.resolution <= 8192:
            raise ValueError(
                f"resolution must be an int in [1, 8192] pixels, got {self.resolution!r}"
            )
        _check_range("depth_noise_std", self.depth_noise_std, 0.0, math.inf, "[0, inf) m")
        _check_range("drop_fraction", self.drop_fraction, 0.0, 1.0, "[0, 1)", high_open=True)
        _check_range("visibility_tolerance", self.visibility_tolerance, 0.0, math.inf, "[0, inf) m")


def _is_finite_number(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and bool(np.isfinite(x))


def _check_range(name, value, low, high, text, *, low_open=False, high_open=False) -> None:
    ok = _is_finite_number(value) and not isinstance(value, bool)
    if ok:
        ok = (value > low if low_open else value >= low) and (
            value < high if high_open else value <= high
        )
    if not ok:
        raise ValueError(f"{name} must be in {text}, got {value!r}")


@dataclass
class Observation:
    """What the camera saw of one world.

    Attributes:
        points: (N, 3) float32 observed points, world frame, metres: the exact ray hits of the
            sampled pixels (moved along their rays by the depth noise, if any).
        vertex_ids: (N,) int64 the mesh vertex each point traces to: the vertex of the hit
            triangle with the largest barycentric weight. Near the rim of an opening that
            vertex may itself be hidden (e.g. a back vertex seen through the neck).
        visible: (V,) bool, True where the vertex is in the image and the ray from the camera
            centre to it meets no cloth more than ``visibility_tolerance`` before the vertex.
        depth: (H, W) float32 depth along the optical axis (``height - z``), metres; ``inf``
            where the pixel sees no cloth. Carries the depth noise, if any.
        mask: (H, W) bool, True where the pixel's ray hits cloth.
        face_ids: (N,) int64 the mesh triangle each point lies on.
        barycentrics: (N, 3) float32 the point's weights on that triangle's three vertices
            (in the order of ``faces[face_ids]``), so ``(barycentrics[:, :, None] *
            vertices[faces[face_ids]]).sum(1)`` is the same surface place in any other state
            of the mesh, the flat rest state included.
    """

    points: np.ndarray
    vertex_ids: np.ndarray
    visible: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    face_ids: np.ndarray
    barycentrics: np.ndarray


@wp.kernel
def _cast_pixels(
    mesh: wp.uint64,
    origin: wp.vec3,
    resolution: int,
    inv_focal: float,
    max_t: float,
    depth: wp.array[wp.float32],
    face: wp.array[wp.int32],
    bary: wp.array[wp.vec3],
    hit: wp.array[wp.vec3],
):
    tid = wp.tid()
    row = tid // resolution
    col = tid - row * resolution
    half = 0.5 * float(resolution)
    ray = wp.vec3(
        (float(col) + 0.5 - half) * inv_focal, (half - float(row) - 0.5) * inv_focal, -1.0
    )
    direction = wp.normalize(ray)
    query = wp.mesh_query_ray(mesh, origin, direction, max_t)
    if query.result:
        p = origin + query.t * direction
        depth[tid] = origin[2] - p[2]
        face[tid] = query.face
        bary[tid] = wp.vec3(query.u, query.v, 1.0 - query.u - query.v)
        hit[tid] = p
    else:
        depth[tid] = 0.0
        face[tid] = -1
        bary[tid] = wp.vec3(0.0, 0.0, 0.0)
        hit[tid] = wp.vec3(0.0, 0.0, 0.0)


@wp.kernel
def _unoccluded(
    mesh: wp.uint64,
    origin: wp.vec3,
    points: wp.array[wp.vec3],
    tolerance: float,
    out: wp.array[wp.int32],
):
    tid = wp.tid()
    offset = points[tid] - origin
    distance = wp.length(offset)
    out[tid] = 0
    if offset[2] < 0.0 and distance > tolerance:
        query = wp.mesh_query_ray(mesh, origin, offset / distance, distance - tolerance)
        if not query.result:
            out[tid] = 1


@dataclass
class _MeshEntry:
    faces: np.ndarray  # (F, 3) int32, a private copy to detect changes
    points: wp.array
    mesh: wp.Mesh


class TopDownCamera:
    """A pinhole depth camera above the table looking straight down, one ray per pixel.

    Args:
        config: camera settings; defaults to ``CameraConfig()``.
        device: Warp device the rays are cast on, e.g. ``"cpu"`` or ``"cuda:0"``.

    One ``wp.Mesh`` is kept per world index and refitted when that world's positions change;
    it is rebuilt when the world's face array (or vertex count) changes.
    """

    def __init__(self, config: CameraConfig | None = None, *, device: str = "cpu") -> None:
        self.config = CameraConfig() if config is None else config
        if not isinstance(self.config, CameraConfig):
            raise ValueError(f"config must be a CameraConfig, got {type(self.config).__name__}")
        wp.init()
        self.device = wp.get_device(device)
        self._meshes: dict[int, _MeshEntry] = {}

    @property
    def focal_length(self) -> float:
        """Focal length, pixels."""
        c = self.config
        return 0.5 * c.resolution / math.tan(math.radians(c.fov_deg) / 2.0)

    @property
    def centre(self) -> np.ndarray:
        """(3,) float64 camera centre, world frame, metres."""
        c = self.config
        return np.array([c.target[0], c.target[1], c.height])

    def pixel_footprint(self, depth: float) -> float:
        """Side of one pixel's square footprint on a plane ``depth`` metres below the camera, m."""
        return float(depth) / self.focal_length

    def pixel_to_ray(self, pixels: np.ndarray) -> np.ndarray:
        """Unit ray directions through continuous pixel coordinates.

        Args:
            pixels: (N, 2) pixel coordinates ``(u, v)`` = (column, row); pixel ``(row, col)``
                spans ``[col, col + 1) x [row, row + 1)`` and has its centre at
                ``(col + 0.5, row + 0.5)``.

        Returns:
            (N, 3) float64 unit directions, world frame; every ray starts at :attr:`centre`.
        """
        uv = _as_array("pixels", pixels, 2)
        half = 0.5 * self.config.resolution
        f = self.focal_length
        ray = np.stack([(uv[:, 0] - half) / f, (half - uv[:, 1]) / f, -np.ones(len(uv))], 1)
        return ray / np.linalg.norm(ray, axis=1, keepdims=True)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Continuous pixel coordinates of world points (the inverse of :meth:`pixel_to_ray`).

        Args:
            points: (N, 3) world points, metres.

        Returns:
            (N, 2) float64 ``(u, v)`` = (column, row) coordinates: the point falls in pixel
            ``(floor(v), floor(u))`` when both lie in ``[0, resolution)``. NaN for points not
            below the camera (z >= height).
        """
        p = _as_array("points", points, 3)
        depth = self.config.height - p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(depth > 0.0, self.focal_length / depth, np.nan)
        half = 0.5 * self.config.resolution
        u = half + (p[:, 0] - self.config.target[0]) * scale
        v = half - (p[:, 1] - self.config.target[1]) * scale
        return np.stack([u, v], axis=1)

    def observe(
        self,
        positions: list[np.ndarray],
        faces: list[np.ndarray],
        n_points: int,
        *,
        seed: int,
        worlds: list[int] | None = None,
    ) -> list[Observation]:
        """Renders each world's cloth and samples a point cloud from it.

        Args:
            positions: one (V_w, 3) array of vertex positions per world, metres, z up.
            faces: one (F_w, 3) int array of triangles per world, indices into its positions.
            n_points: points to sample per world. Pixels are drawn uniformly from the cloth
                pixels without replacement; only when a world shows fewer cloth pixels than
                ``n_points`` are they drawn with replacement (so points repeat). A world with
                no cloth pixel gives no points. ``drop_fraction`` then drops
                ``round(drop_fraction * n_points)`` of them at random.
            seed: seeds the sampling and noise; world ``w`` uses ``default_rng([seed, w])``, so
                the same seed, world index and scene give the same observation.
            worlds: the world index of each entry (default ``0, 1, ...``), e.g. to observe a
                few worlds of a scene.

        Returns:
            One :class:`Observation` per world, in order.

        Raises:
            ValueError: lists of different lengths, bad shapes, non-finite positions, face
                indices out of range, or a bad ``n_points`` or ``seed``.
        """
        if not isinstance(positions, list | tuple) or not isinstance(faces, list | tuple):
            raise ValueError("positions and faces must be lists of arrays, one per world")
        if len(positions) != len(faces):
            raise ValueError(
                f"positions and faces must have one entry per world, got {len(positions)} "
                f"positions and {len(faces)} faces"
            )
        if not isinstance(n_points, int | np.integer) or n_points < 1:
            raise ValueError(f"n_points must be an int >= 1, got {n_points!r}")
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {seed!r}")
        worlds = range(len(positions)) if worlds is None else list(worlds)
        if len(worlds) != len(positions):
            raise ValueError(
                f"worlds must name one world per entry of positions ({len(positions)}), "
                f"got {len(worlds)}"
            )
        return [
            self._observe_world(int(w), p, f, int(n_points), int(seed))
            for w, p, f in zip(worlds, positions, faces, strict=True)
        ]

    def _observe_world(self, world, positions, faces, n_points, seed) -> Observation:
        points, tris = _check_world(world, positions, faces)
        mesh = self._mesh(world, points, tris)
        depth, face, bary, hit = self._cast(mesh)
        mask = face >= 0
        rng = np.random.default_rng([seed, world])
        if self.config.depth_noise_std > 0.0:
            ray = self._pixel_rays()  # (H*W, 3), z = -1: a step of 1 m in depth along the ray
            noise = rng.normal(0.0, self.config.depth_noise_std, size=int(mask.sum()))
            depth[mask] += noise
            hit[mask] += noise[:, None] * ray[mask]
        pixels = _sample_pixels(np.flatnonzero(mask), n_points, self.config.drop_fraction, rng)
        hit_face = tris[face[pixels]]  # (N, 3)
        corner = np.argmax(bary[pixels], axis=1)
        res = self.config.resolution
        depth = np.where(mask, depth, np.inf).astype(np.float32)
        return Observation(
            points=hit[pixels].astype(np.float32),
            vertex_ids=hit_face[np.arange(len(pixels)), corner].astype(np.int64),
            visible=self._visible(mesh, points),
            depth=depth.reshape(res, res),
            mask=mask.reshape(res, res),
            face_ids=face[pixels].astype(np.int64),
            barycentrics=bary[pixels].astype(np.float32),
        )

    def _mesh(self, world: int, points: np.ndarray, tris: np.ndarray) -> _MeshEntry:
        entry = self._meshes.get(world)
        if (
            entry is None
            or entry.points.shape[0] != len(points)
            or not np.array_equal(entry.faces, tris)
        ):
            wp_points = wp.array(points, dtype=wp.vec3, device=self.device)
            indices = wp.array(tris.reshape(-1), dtype=wp.int32, device=self.device)
            entry = _MeshEntry(tris.copy(), wp_points, wp.Mesh(points=wp_points, indices=indices))
            self._meshes[world] = entry
        else:
            entry.points.assign(points)
            entry.mesh.refit()
        return entry

    def _cast(self, entry: _MeshEntry):
        """(P,) depth, face, (P, 3) barycentrics and hit points of the P = H * W pixel rays."""
        n = self.config.resolution**2
        depth = wp.empty(n, dtype=wp.float32, device=self.device)
        face = wp.empty(n, dtype=wp.int32, device=self.device)
        bary = wp.empty(n, dtype=wp.vec3, device=self.device)
        hit = wp.empty(n, dtype=wp.vec3, device=self.device)
        wp.launch(
            _cast_pixels,
            dim=n,
            inputs=[
                entry.mesh.id,
                wp.vec3(*self.centre),
                self.config.resolution,
                1.0 / self.focal_length,
                _MAX_T,
            ],
            outputs=[depth, face, bary, hit],
            device=self.device,
        )
        return depth.numpy(), face.numpy(), bary.numpy(), hit.numpy()

    def _visible(self, entry: _MeshEntry, points: np.ndarray) -> np.ndarray:
        out = wp.empty(len(points), dtype=wp.int32, device=self.device)
        wp.launch(
            _unoccluded,
            dim=len(points),
            inputs=[
                entry.mesh.id,
                wp.vec3(*self.centre),
                entry.points,
                float(self.config.visibility_tolerance),
            ],
            outputs=[out],
            device=self.device,
        )
        uv = self.project(points)
        res = self.config.resolution
        with np.errstate(invalid="ignore"):
            in_view = np.all((uv >= 0.0) & (uv < res), axis=1)
        return (out.numpy() == 1) & in_view

    def _pixel_rays(self) -> np.ndarray:
        """(H*W, 3) float32 un-normalised pixel-centre rays scaled to z = -1, row-major."""
        res = self.config.resolution
        centres = np.arange(res) + 0.5
        v, u = np.meshgrid(centres, centres, indexing="ij")
        half, f = 0.5 * res, self.focal_length
        ray = np.stack([(u - half) / f, (half - v) / f, -np.ones_like(u)], axis=-1)
        return ray.reshape(-1, 3).astype(np.float32)


def _as_array(name: str, value, width: int) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}), got {a.shape}")
    return a


def _check_world(world: int, positions, faces) -> tuple[np.ndarray, np.ndarray]:
    """The world's positions as (V, 3) float32 and faces as (F, 3) int32, checked."""
    points = np.asarray(positions)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"positions[{world}] must have shape (V, 3), V >= 1, got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"positions[{world}] has NaN or infinite values")
    tris = np.asarray(faces)
    if tris.ndim != 2 or tris.shape[1] != 3 or len(tris) == 0:
        raise ValueError(f"faces[{world}] must have shape (F, 3), F >= 1, got {tris.shape}")
    if not np.issubdtype(tris.dtype, np.integer):
        raise ValueError(f"faces[{world}] must be integers, got {tris.dtype}")
    if tris.min() < 0 or tris.max() >= len(points):
        raise ValueError(
            f"faces[{world}] indices must be in [0, {len(points)}), got "
            f"[{tris.min()}, {tris.max()}]"
        )
    return np.ascontiguousarray(points, dtype=np.float32), np.ascontiguousarray(tris, np.int32)


def _sample_pixels(
    candidates: np.ndarray, n_points: int, drop_fraction: float, rng: np.random.Generator
) -> np.ndarray:
    """Flat indices of the sampled pixels: n_points of candidates, less the dropped ones."""
    if len(candidates) == 0:
        return candidates
    replace = len(candidates) < n_points
    chosen = rng.choice(candidates, size=n_points, replace=replace)
    n_drop = round(drop_fraction * n_points)
    if n_drop:
        keep = np.sort(rng.permutation(n_points)[: n_points - n_drop])
        chosen = chosen[keep]
    return chosen
