"""The layer emitter's room test against brute force, and its emission rule on a blocked and a free cross-section."""

import numpy as np

from riverstudy.sph.emitter import EMIT_GAP, NEAR_BAND, LayerEmitter, room_to_emit


def _brute_room(candidates, positions, center, tangent, band, gap):
    along = (positions - center) @ tangent
    near = positions[np.abs(along) < band]
    if not len(near):
        return np.ones(len(candidates), dtype=bool)
    gap2 = ((candidates[:, None, :] - near[None, :, :]) ** 2).sum(axis=-1).min(axis=1)
    return gap2 >= gap * gap


def test_room_to_emit_equals_brute_force():
    rng = np.random.default_rng(4)
    center = np.array([0.3, -0.2, 0.1])
    tangent = np.array([0.6, 0.8, 0.0])
    spacing = 0.02
    candidates = center + rng.uniform(-0.1, 0.1, (150, 3)) * np.array([1.0, 1.0, 1.0])
    positions = center + rng.uniform(-0.15, 0.15, (800, 3))
    free = room_to_emit(candidates, positions, center, tangent, NEAR_BAND * spacing, EMIT_GAP * spacing)
    expected = _brute_room(candidates, positions, center, tangent, NEAR_BAND * spacing, EMIT_GAP * spacing)
    np.testing.assert_array_equal(free, expected)
    assert 0 < free.sum() < len(free)  # both outcomes occur
    assert room_to_emit(candidates, positions[:0], center, tangent, 0.04, 0.018).all()


def test_emitter_waits_for_the_layer_in_front_and_then_emits_a_full_layer():
    spacing = 0.02
    emitter = LayerEmitter(center=[0.0, 0.0, 0.0], tangent=[1.0, 0.0, 0.0], lateral=[0.0, 1.0, 0.0], width=0.2,
                           height=0.1, spacing=spacing, speed=1.0, jitter=0.05, seed=3)
    first, velocities = emitter.emit(np.zeros((0, 3)))
    assert len(first) == emitter.layer_size
    np.testing.assert_allclose(velocities, np.tile([1.0, 0.0, 0.0], (len(first), 1)))
    # The layer just emitted blocks every lattice point; moved on by 1.2 spacings (more than the gap and the jitter) it blocks none.
    assert len(emitter.emit(first)[0]) == 0
    assert len(emitter.emit(first + [1.2 * spacing, 0.0, 0.0])[0]) == emitter.layer_size
