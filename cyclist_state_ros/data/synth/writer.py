"""Write a rendered synthetic sequence in the TDCB layout plus its ground truth and VIA wheels.

Per frame: leftImg8bit PNG, labelData JSON (cyclist boxes), camera JSON. Per sequence: the
ground-truth JSON (data/groundtruth.py). Per split: {root}/via/{split}/via_region_data.json with an
ellipse region per wheel whose visible fraction reaches `via_min_visible`, filenames relative to
{root}/leftImg8bit/{split}/tsinghuaDaimlerDataset; merged with what is already there. Every file is
written atomically, so an interrupted run leaves only complete files (a sequence's ground truth
and VIA entries appear once all its frames are written).
"""
from __future__ import annotations

from dataclasses import asdict
import math
from pathlib import Path
from typing import Callable

from cyclist_state_ros.core.camera import CameraModel, camera_to_tdcb_json
from cyclist_state_ros.data.groundtruth import (CollisionTruth, SequenceTruth, ground_truth_path,
                                                write_ground_truth)
from cyclist_state_ros.data.synth.render import CyclistBox, SequenceRenderer
from cyclist_state_ros.data.synth.scenarios import SceneSpec
from cyclist_state_ros.data.tdcb import (LabelBox, LabelFile, tdcb_filename, tdcb_path,
                                         write_camera, write_image, write_label_file)
from cyclist_state_ros.data.via import ViaImage, ViaRegion, write_via


def sequence_id(scene: SceneSpec) -> str:
    return f'synth-{scene.scenario}-s{scene.seed}'


def via_path(root: Path, split: str) -> Path:
    return Path(root) / 'via' / split / 'via_region_data.json'


def occlusion_tags(box: CyclistBox) -> list[str]:
    """TDCB tags: the highest occlusion class that applies, and out_of_image."""
    tags = []
    if box.out_of_image:
        tags.append('out_of_image')
    for level in (80, 40, 10):
        if box.occluded > level / 100.0:
            tags.append(f'occluded>{level}')
            break
    return tags


def collision_truth(scene: SceneSpec) -> list[CollisionTruth]:
    out = []
    for cyc in scene.cyclists:
        if cyc.collision_time is None:
            out.append(CollisionTruth(trackid=cyc.trackid, collides=False))
        else:
            # The first frame at or after the contact: the first one showing it.
            frame = min(int(math.ceil(cyc.collision_time * scene.fps - 1e-9)), scene.frames - 1)
            out.append(CollisionTruth(trackid=cyc.trackid, collides=True,
                                      time=float(cyc.collision_time), frame=frame))
    return out


def write_sequence(root: Path, split: str, scene: SceneSpec, camera: CameraModel,
                   renderer: SequenceRenderer, via_min_visible: float = 0.25,
                   on_frame: Callable[[int], None] | None = None) -> SequenceTruth:
    seq = sequence_id(scene)
    frames = []
    via_images: dict[str, ViaImage] = {}
    for i in range(scene.frames):
        rendered = renderer.render(i)
        image_path = tdcb_path(root, 'leftImg8bit', split, seq, i)
        write_image(image_path, rendered.image)
        children = [LabelBox(mincol=b.box[0], minrow=b.box[1], maxcol=b.box[2], maxrow=b.box[3],
                             identity='cyclist', trackid=b.trackid, uniqueid=1 + i * 16 + k,
                             tags=occlusion_tags(b))
                    for k, b in enumerate(rendered.boxes)]
        label = LabelFile(imagename=image_path.name, children=children,
                          extra={'@converter': 'cyclist-state synth', '@version': 3,
                                 '@source': f'synthetic {scene.scenario} seed {scene.seed}'})
        write_label_file(tdcb_path(root, 'labelData', split, seq, i), label)
        write_camera(tdcb_path(root, 'camera', split, seq, i), camera)
        regions = [ViaRegion.from_ellipse(wt.ellipse, wt.wheel) for wt in rendered.truth.wheels
                   if wt.visible_fraction >= via_min_visible]
        via_images[tdcb_filename('leftImg8bit', seq, i)] = ViaImage(
            size=image_path.stat().st_size, regions=regions)
        frames.append(rendered.truth)
        if on_frame is not None:
            on_frame(i)
    truth = SequenceTruth(sequence=seq, scenario=scene.scenario, seed=scene.seed, fps=scene.fps,
                          image_width=camera.width, image_height=camera.height,
                          camera=camera_to_tdcb_json(camera),
                          ego_vehicle=asdict(scene.ego_vehicle),
                          collisions=collision_truth(scene), frames=frames)
    write_ground_truth(ground_truth_path(root, split, seq), truth)
    write_via(via_path(root, split), via_images, merge=True)
    return truth
