"""Character animation: clips, fades, the network's hand-back, rigid bones at 90 Hz."""

from __future__ import annotations

import numpy as np
import pytest

from tests.play.helpers import library, random_network, synthetic_clips
from touche import ToucheError
from touche.runtime.animation import SUBSTEPS, CharacterAnimator, FloorTransform
from touche.runtime.clips import ClipLibrary, active_range, contact_frames
from touche.runtime.kernels import HAVE_NUMBA, interpolate_bones, interpolate_bones_numpy, rigid_fit, rigid_fit_numpy
from touche.runtime.rigid import RigidFit
from touche.runtime.synthesis import CharacterPose, blend_poses, fade_weight

COMPILED = [False, pytest.param(True, marks=pytest.mark.skipif(not HAVE_NUMBA, reason="no numba"))]


def bone_errors(skeleton, p: np.ndarray) -> np.ndarray:
    rest = skeleton.rest_positions()
    pairs = [(a, b) for a, b in skeleton.bones() if a > 0]
    got = np.array([np.linalg.norm(p[b] - p[a]) for a, b in pairs])
    want = np.array([np.linalg.norm(rest[b] - rest[a]) for a, b in pairs])
    return np.abs(got / want - 1)


def test_the_library_sorts_clips_and_cuts_attacks_to_the_strike():
    lib = library()
    assert sorted(lib.attacks) == list(range(1, 9))
    assert lib.walks and lib.idles and lib.blocks
    _, clips = synthetic_clips()
    attack = next(c for c in clips if c.kind == "attack")
    lo, hi = active_range(attack)
    s = attack.attrs["strike"]
    assert lo < s["start"] < s["hit"] < hi < s["end"]  # from the wind-up to the follow-through
    no_attr = attack.replace(attrs={})
    lo2, hi2 = active_range(no_attr)  # found from the tip's speed alone
    assert abs(lo2 - lo) <= 6 and abs(hi2 - hi) <= 3
    rng = np.random.default_rng(0)
    assert lib.attack(3, rng).direction == 3
    defence = next(c for c in clips if c.kind == "defence")
    truth = defence.attrs["contacts"]
    assert contact_frames(defence) == truth  # the studio's own contact frames
    found = contact_frames(defence.replace(attrs={}))  # found from the blades alone
    near = lambda f, frames: min(abs(f - c) for c in frames) <= 20  # noqa: E731
    assert all(near(c, found) for c in truth)
    assert sum(near(f, truth) for f in found) >= 0.8 * len(found)
    block = lib.block_for(lib.blocks[0].key + 0.001)
    assert block is lib.blocks[0]


def test_the_library_refuses_clips_it_cannot_play():
    skeleton, clips = synthetic_clips()
    with pytest.raises(ToucheError, match="no attack clips"):
        ClipLibrary(skeleton, [c for c in clips if c.kind != "attack"])
    slow = [clips[0].replace(fps=60.0)] + list(clips[1:])
    with pytest.raises(ToucheError, match="60 fps"):
        ClipLibrary(skeleton, slow)


@pytest.mark.parametrize("compiled", COMPILED)
def test_rigid_fit_keeps_bone_lengths_and_the_hands(compiled):
    skeleton, _ = synthetic_clips()
    lib = library()
    fit = RigidFit(skeleton)
    fit.compiled = compiled
    rng = np.random.default_rng(1)
    for k in range(20):
        pose = lib.idles[0].pose(k * 5)  # a guard: the elbows bent, the wrists within reach
        noisy = CharacterPose(pose.joint_pos + rng.normal(0, 0.02, pose.joint_pos.shape), None, pose.sword, axes=pose.axes)
        out = fit.fit(noisy)
        assert bone_errors(skeleton, out.joint_pos).max() < 1e-9
        for wrist in ("left_hand", "right_hand"):  # reachable: the wrists stay where predicted
            j = skeleton.index(wrist)
            np.testing.assert_allclose(out.joint_pos[j], noisy.joint_pos[j], atol=1e-9)
        np.testing.assert_allclose(out.sword, pose.sword, atol=1e-9)
    # a wrist out of reach comes back to the arm's length and the blade moves with it
    far = pose.joint_pos.copy()
    far[skeleton.index("right_hand")] += [-1.0, 0.0, 0.0]
    out = fit.fit(CharacterPose(far, None, pose.sword, axes=pose.axes))
    moved = out.joint_pos[skeleton.index("right_hand")] - far[skeleton.index("right_hand")]
    np.testing.assert_allclose(out.sword - pose.sword, np.stack([moved, moved]), atol=1e-9)
    assert bone_errors(skeleton, out.joint_pos).max() < 1e-9


def test_the_compiled_kernels_equal_their_numpy_twins():
    if not HAVE_NUMBA:
        pytest.skip("no numba")
    skeleton, _ = synthetic_clips()
    fit = RigidFit(skeleton)
    rng = np.random.default_rng(2)
    pose = library().walks[0][0].pose(5)
    pred = pose.joint_pos + rng.normal(0, 0.05, pose.joint_pos.shape)
    args = (pred, pose.axes.copy(), pose.sword.copy(), fit.parents, fit.length, fit.chain, fit.arms, fit.sword_hand)
    for a, b in zip(rigid_fit(*args), rigid_fit_numpy(*args)):
        np.testing.assert_allclose(a, b, atol=1e-10)
    pb = pose.joint_pos + rng.normal(0, 0.05, pose.joint_pos.shape)
    np.testing.assert_allclose(interpolate_bones(pose.joint_pos, pb, 0.4, fit.parents),
                               interpolate_bones_numpy(pose.joint_pos, pb, 0.4, fit.parents), atol=1e-12)


def test_ninety_hertz_poses_lie_between_keyframes_with_rigid_bones():
    skeleton, _ = synthetic_clips()
    lib = library()
    clip = lib.attacks[2][0]
    anim = CharacterAnimator(clip.pose(0), None, skeleton, fade_s=0.0)
    anim.play(clip, "attack")
    blade = np.zeros((2, 3))
    worst = 0.0
    for _ in range(clip.n_frames - 1):
        anim.tick(blade)
        assert anim.pose_at(0) is anim.key
        for sub in range(1, SUBSTEPS):
            p = anim.pose_at(sub).joint_pos
            lo, hi = np.minimum(anim.key.joint_pos, anim.next.joint_pos), np.maximum(anim.key.joint_pos, anim.next.joint_pos)
            assert np.all(p[0] >= lo[0] - 1e-9) and np.all(p[0] <= hi[0] + 1e-9)  # the root in between
            worst = max(worst, bone_errors(skeleton, p).max() - bone_errors(skeleton, anim.key.joint_pos).max())
    assert worst < 0.01  # no shorter than the clip's own bones, to within 1 %


def test_a_fade_blends_from_the_outgoing_to_the_incoming_motion():
    skeleton, _ = synthetic_clips()
    lib = library()
    a, b = lib.idles[0], lib.attacks[5][0]
    anim = CharacterAnimator(a.pose(0), None, skeleton, fade_s=0.2)
    anim.play(a, "idle", loop=True)
    for _ in range(10):
        anim.tick(np.zeros((2, 3)))
    anim.play(b, "attack")
    poses = [anim.tick(np.zeros((2, 3))) for _ in range(8)]
    # tick k of the fade: the outgoing idle (still playing) and the attack blended by fade_weight,
    # back on the skeleton's bone lengths
    for k, pose in enumerate(poses[:5], 1):
        w = fade_weight(k / 30, 0.2)
        want = RigidFit(skeleton).fit(blend_poses(a.pose(10 + k - 1), b.pose(k - 1), w))
        np.testing.assert_allclose(pose.joint_pos, want.joint_pos, atol=1e-9)
    assert not anim.fading
    np.testing.assert_allclose(poses[-1].joint_pos, b.pose(7).joint_pos)


def test_the_network_restarts_from_the_blended_pose_and_follows_clips():
    skeleton, _ = synthetic_clips()
    lib = library()
    net = random_network(skeleton.n_joints)
    first = lib.guard_pose()
    anim = CharacterAnimator(first, net, skeleton, fade_s=0.2)
    blade = np.array([[0.0, 1.3, 0.6], [0.0, 1.2, 1.5]])
    for _ in range(5):
        anim.tick(blade)
        assert anim.synth.pose is anim.next  # the network goes on from what is shown
    clip = lib.attacks[1][0]
    anim.play(clip, "attack")
    for _ in range(12):
        pose = anim.tick(blade)
        assert anim.synth.pose is pose  # followed while the clip plays (observe)
    shown = anim.next
    anim.play_network()
    assert anim.synth.pose is shown
    for _ in range(10):
        pose = anim.tick(blade)
        assert anim.synth.pose is pose


def test_floor_transforms_compose():
    lib = library()
    pose = lib.walks[0][0].pose(3)
    t1, t2 = FloorTransform(0.3, 1.0, -0.5), FloorTransform(-1.1, 0.2, 0.4)
    both = t1.then(t2)
    np.testing.assert_allclose(both.apply(pose).joint_pos, t2.apply(t1.apply(pose)).joint_pos, atol=1e-12)
    np.testing.assert_allclose(both.apply(pose).joint_rot, t2.apply(t1.apply(pose)).joint_rot, atol=1e-9)
