"""SSv2 + Something-Else as a build source: the listing and its boxes for a distributed build.

`ssv2_listing` reads the label files and box files (`ssv2`) through a domain's template map
into the build's internal form (`gp_jax.data.listing`). Made for a Beam runner
(`with_boxes=False`), the candidates carry no boxes and the listing's `box_source`
(`SomethingElseBoxes`) tells the pipeline's workers how to stream them out of the part files
and join them by video id: the build itself knows no box format.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterator, Mapping, Sequence, Set
from pathlib import Path

from gp_jax.data.build import BuildError, Domain
from gp_jax.data.listing import Listing, VideoBoxes
from gp_jax.envs.twentybn import ssv2


@dataclasses.dataclass(frozen=True)
class SomethingElseBoxes:
    """Something-Else part files as a `gp_jax.data.listing.BoxSource` (picklable: it goes
    to the workers).

    Attributes:
      files: the part files, in the order their records take precedence.
      objects: object names in record order.
      categories: Something-Else standard_category -> object name.
    """

    files: tuple[str, ...]
    objects: tuple[str, ...]
    categories: Mapping[str, str]

    def read(self, path: str, keep: Set[str]) -> Iterator[tuple[str, VideoBoxes]]:
        """One part file's videos in `keep`, streamed: (video id, `VideoBoxes`)."""
        for _, vid, vb in ssv2.iter_boxes([path], self.objects, self.categories, keep):
            yield vid, vb

    def merge(self, a: VideoBoxes, b: VideoBoxes) -> VideoBoxes:
        """A video in two parts: the frames of both, the earlier part's where both have one."""
        return ssv2.merge_boxes(a, b)


def ssv2_listing(
    labels_dir: str | os.PathLike,
    videos_dir: str | os.PathLike,
    box_paths: Sequence[str | os.PathLike],
    domain: Domain,
    with_boxes: bool = True,
    progress: Callable[[int], None] | None = None,
) -> Listing:
    """SSv2 + Something-Else through the domain's template map, in the internal form.

    The domain's `categories` map Something-Else categories to its objects (none given:
    `ssv2.DEFAULT_CATEGORIES`, hand -> hand, 0000 -> a, 0001 -> b, 0002 -> c).
    `with_boxes=False` (for a Beam runner): the candidates carry no boxes, and
    `Listing.box_source` names the box files the pipeline joins by video id.
    `progress`: called with the bytes of box files read.
    """
    if domain.call_for is None:
        raise BuildError(f"domain {domain.name!r} has no SSv2 template map (call_for)")
    objects = tuple(domain.pddl.objects)
    categories = dict(domain.categories or ssv2.DEFAULT_CATEGORIES)
    listing = ssv2.listing(
        ssv2.read_labels(labels_dir), box_paths, Path(videos_dir), objects, domain.call_for,
        categories, with_boxes=with_boxes, progress=progress,
    )  # fmt: skip
    if not with_boxes:
        files = tuple(str(p) for p in ssv2.box_files(box_paths))
        listing.box_source = SomethingElseBoxes(files, objects, categories)
    return listing
