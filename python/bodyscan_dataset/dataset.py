"""Reading a bodyscan dataset: a directory of MCAP shards of labelled LiDAR samples and their manifest.

Sample `i` (global, 0-based) is one message on each dataset topic, all logged at `i × 100 ms`, so a shard
plays at 10 Hz in Foxglove and the log time alone says which sample a message belongs to. The manifest
says which shard holds which samples; the labels say which split each sample is in.
"""
from __future__ import annotations

import bisect
import hashlib
import json
import operator
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Union

import numpy as np
from mcap.reader import make_reader

from .protobuf import WireError, decode_point_cloud, decode_raw_image

FORMAT = "bodyscan-dataset"
FORMAT_VERSION = 1
# Samples are logged 100 ms apart: sample i at i × SAMPLE_PERIOD_NS nanoseconds.
SAMPLE_PERIOD_NS = 100_000_000


class DatasetError(Exception):
    """A dataset directory, manifest or shard that does not follow the bodyscan dataset format."""


@dataclass
class Sample:
    """One labelled LiDAR sample.

    `index` is the global sample index (log time = index × 100 ms). `points` is a structured array with
    one member per cloud field, in the sensor frame: `x`, `y`, `z` (m), `intensity`, `time` (s since the
    sweep started), `instance` (1 = the sampled person, 2.. = occluding people, 0 = background), `ring`
    and `part` (body part id, 0 = none). It holds returns only and is a read-only view of the message
    bytes. `labels` is the decoded JSON label (positions and joints in m, sensor frame; angles in rad).
    `depth_image` is seed 001's (height, width) float32 depth image, top row first, values in [0, 1]
    (0 = no point, 0.5 = on the image plane), or None when the dataset has no depth topic.
    """

    index: int
    points: np.ndarray
    labels: Dict[str, Any]
    depth_image: Optional[np.ndarray] = None

    @property
    def person_points(self) -> np.ndarray:
        """The points on the sampled person (instance 1), as a new structured array."""
        return self.points[self.points["instance"] == 1]

    @property
    def xyz(self) -> np.ndarray:
        """Every point's position in the sensor frame (m), as a new (N, 3) float32 array."""
        p = self.points
        return np.stack((p["x"], p["y"], p["z"]), axis=-1).astype(np.float32, copy=False)


def open_dataset(path: Union[str, Path], split: Optional[str] = None, verify: bool = False,
                 transform: Optional[Callable[[Sample], Any]] = None) -> "BodyscanDataset":
    """Opens the dataset in directory `path` (or at its `manifest.json`).

    `split` ("train", "val", "test") selects that split's samples; None selects all. `verify=True`
    checks each shard's size and SHA-256 against the manifest before returning (it reads every byte);
    by default nothing is checked beyond the manifest itself. `transform` is applied to each Sample
    that indexing or iteration returns.
    """
    return BodyscanDataset(path, split=split, verify=verify, transform=transform)


class BodyscanDataset:
    """The samples of a dataset directory, or of one split: a map-style dataset.

    `len(ds)` and `ds[k]` (the k-th sample of the selection, in sample order) are all that
    `torch.utils.data.DataLoader` needs, so a DataLoader over it works without this package depending
    on torch; a `transform` turns each Sample into what the model takes. Iterating streams the shards
    one after another in sample order, holding one MCAP chunk at a time.
    """

    def __init__(self, path: Union[str, Path], split: Optional[str] = None, verify: bool = False,
                 transform: Optional[Callable[[Sample], Any]] = None):
        self.directory, self.manifest = _load_manifest(Path(path))
        splits = self.manifest["splits"]
        if split is not None and split not in splits:
            raise ValueError(f"no split {split!r} in {self.directory}; it has {sorted(splits)}")
        self.split = split
        self.transform = transform
        topics = self.manifest["topics"]
        self._points_topic = topics["points"]
        self._labels_topic = topics["labels"]
        self._depth_topic = topics.get("depth_image")
        self._topics = [t for t in (self._points_topic, self._labels_topic, self._depth_topic) if t]
        # Empty shards hold nothing to look up; the rest tile 0..samples (checked by _load_manifest).
        self._shards = [s for s in self.manifest["shards"] if s["samples"] > 0]
        self._shard_starts = [s["first_sample"] for s in self._shards]
        self._reader_cache: Optional[_ShardReader] = None
        self._scalar_labels: Optional[Dict[str, np.ndarray]] = None  # over all samples
        self._split_indices: Optional[np.ndarray] = None
        if verify:
            self.verify()

    # --- the selection ---------------------------------------------------------------------------

    def __len__(self) -> int:
        if self.split is None:
            return int(self.manifest["samples"])
        return int(self.manifest["splits"][self.split]["samples"])

    def __getitem__(self, k: int) -> Any:
        """The k-th sample of the selection (negative k counts from the end), transformed if asked.

        With a split selected, the first call reads every label once to learn which samples the split
        holds; after that each call reads the one chunk holding the sample.
        """
        asked = operator.index(k)
        n = len(self)
        k = asked + n if asked < 0 else asked
        if not 0 <= k < n:
            raise IndexError(f"sample {asked} of a selection of {n}")
        index = k if self.split is None else int(self._selection()[k])
        return self._apply(self._read_sample(index))

    def __iter__(self) -> Iterator[Any]:
        """The selected samples in sample order, transformed if asked, streamed shard by shard."""
        for shard in self._shards:
            for sample in self._iter_shard(shard, self.split):
                yield self._apply(sample)

    def iter_batches(self, batch_size: int) -> Iterator[List[Any]]:
        """Lists of `batch_size` consecutive samples (the last may be shorter), streamed like iter()."""
        if batch_size < 1:
            raise ValueError(f"batch_size {batch_size}")
        batch: List[Any] = []
        for sample in self:
            batch.append(sample)
            if len(batch) == batch_size:
                yield batch
                batch = []
        if batch:
            yield batch

    def identities(self, split: Optional[str] = None) -> List[int]:
        """The body identities of `split` as the manifest lists them (default: the selected split, or
        every split's when none is selected)."""
        splits = self.manifest["splits"]
        split = self.split if split is None else split
        if split is None:
            return sorted({int(i) for s in splits.values() for i in s["identities"]})
        if split not in splits:
            raise ValueError(f"no split {split!r}; the dataset has {sorted(splits)}")
        return [int(i) for i in splits[split]["identities"]]

    def labels_table(self) -> Dict[str, np.ndarray]:
        """The scalar labels of the selection, one numpy array per key, in sample order.

        A key is a column when every label's value for it is a number, string, bool or null (null
        becomes NaN in a numeric column); list and object labels (joints, position_m) stay in
        `Sample.labels`. Reads only the labels topic, once; later calls reuse it.
        """
        table = self._all_scalar_labels()
        selection = self._selection()
        if selection is None:
            return dict(table)
        return {key: column[selection] for key, column in table.items()}

    def _selection(self) -> Optional[np.ndarray]:
        """The global indices of the selected split's samples, or None when all are selected."""
        if self.split is None:
            return None
        if self._split_indices is None:
            table = self._all_scalar_labels()
            if "split" not in table:
                raise DatasetError(f"{self.directory}: the labels carry no `split`")
            indices = np.flatnonzero(table["split"] == self.split)
            if len(indices) != len(self):
                raise DatasetError(f"{self.directory}: the manifest gives split {self.split!r} "
                                   f"{len(self)} samples, the labels {len(indices)}")
            self._split_indices = indices
        return self._split_indices

    def _apply(self, sample: Sample) -> Any:
        return sample if self.transform is None else self.transform(sample)

    # --- checking --------------------------------------------------------------------------------

    def verify(self) -> None:
        """Checks every shard file's size and SHA-256 against the manifest; raises DatasetError
        naming each shard that differs."""
        problems = []
        for shard in self.manifest["shards"]:
            path = self.directory / shard["file"]
            if not path.is_file():
                problems.append(f"{shard['file']}: missing")
                continue
            size = path.stat().st_size
            if "bytes" in shard and size != shard["bytes"]:
                problems.append(f"{shard['file']}: {size} bytes, the manifest says {shard['bytes']}")
                continue
            digest = hashlib.sha256()
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    digest.update(block)
            if digest.hexdigest() != str(shard["sha256"]).lower():
                problems.append(f"{shard['file']}: SHA-256 {digest.hexdigest()}, the manifest says "
                                f"{shard['sha256']}")
        if problems:
            raise DatasetError(f"{self.directory}: shards differ from the manifest:\n  "
                               + "\n  ".join(problems))

    # --- reading ---------------------------------------------------------------------------------

    def _shard_path(self, shard: Dict[str, Any]) -> Path:
        path = self.directory / shard["file"]
        if not path.is_file():
            partial = path.with_name(path.name + ".partial")
            why = f" ({partial.name} is there: the shard is still being written)" if partial.exists() else ""
            raise DatasetError(f"{path}: missing{why}")
        return path

    def _shard_of(self, index: int) -> Dict[str, Any]:
        return self._shards[bisect.bisect_right(self._shard_starts, index) - 1]

    def _read_sample(self, index: int) -> Sample:
        """Sample `index` by random access: the time index finds the chunk holding log time index × 100 ms."""
        shard = self._shard_of(index)
        if self._reader_cache is not None and self._reader_cache.pid != os.getpid():
            # A forked DataLoader worker shares the parent's file offset; seeking it would move
            # the parent's reads too, so the worker opens its own.
            self._reader_cache = None
        if self._reader_cache is None or self._reader_cache.file_name != shard["file"]:
            self.close()
            self._reader_cache = _ShardReader(self._shard_path(shard), shard["file"])
        log_time = index * SAMPLE_PERIOD_NS
        group: Dict[str, Any] = {}
        for _, channel, message in self._reader_cache.messages(self._topics, log_time):
            if message.log_time != log_time:
                continue  # a reader without time bounds yields the whole shard
            if channel.topic in group:
                raise DatasetError(f"{shard['file']}: sample {index} has two {channel.topic} messages")
            group[channel.topic] = (channel, message)
        sample = self._build_sample(index, group, shard["file"], None)
        assert sample is not None  # no split filter was given
        return sample

    def _iter_shard(self, shard: Dict[str, Any], split: Optional[str]) -> Iterator[Sample]:
        with open(self._shard_path(shard), "rb") as f:
            reader = make_reader(f)
            for index, group in _sample_groups(reader.iter_messages(topics=self._topics), shard):
                sample = self._build_sample(index, group, shard["file"], split)
                if sample is not None:
                    yield sample

    def _build_sample(self, index: int, group: Dict[str, Any], where: str,
                      split: Optional[str]) -> Optional[Sample]:
        """Decodes one sample's messages; None when its label puts it outside `split`."""
        where = f"{where}: sample {index}"
        labels = _decode_labels(_payload(group, self._labels_topic, "json", where), where)
        if split is not None and labels.get("split") != split:
            return None
        try:
            points = decode_point_cloud(_payload(group, self._points_topic, "protobuf", where)).to_numpy()
            depth = None
            if self._depth_topic:
                depth = decode_raw_image(_payload(group, self._depth_topic, "protobuf", where)).to_numpy()
        except WireError as e:
            raise DatasetError(f"{where}: {e}") from e
        return Sample(index, points, labels, depth)

    def _all_scalar_labels(self) -> Dict[str, np.ndarray]:
        if self._scalar_labels is None:
            columns = _ScalarColumns()
            for shard in self._shards:
                with open(self._shard_path(shard), "rb") as f:
                    messages = make_reader(f).iter_messages(topics=[self._labels_topic])
                    for index, group in _sample_groups(messages, shard):
                        where = f"{shard['file']}: sample {index}"
                        columns.append(_decode_labels(_payload(group, self._labels_topic, "json", where), where))
            self._scalar_labels = columns.to_arrays()
        return self._scalar_labels

    # --- lifetime --------------------------------------------------------------------------------

    def close(self) -> None:
        """Closes the shard that random access keeps open (iteration closes its own)."""
        if self._reader_cache is not None:
            self._reader_cache.file.close()
            self._reader_cache = None

    def __del__(self) -> None:
        # getattr: __init__ may have failed before the cache existed.
        if getattr(self, "_reader_cache", None) is not None:
            self.close()

    def __enter__(self) -> "BodyscanDataset":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __getstate__(self) -> Dict[str, Any]:
        # DataLoader workers started by spawn receive a pickled copy; an open file does not pickle,
        # so each worker opens its own shard on first access.
        state = self.__dict__.copy()
        state["_reader_cache"] = None
        return state

    def __repr__(self) -> str:
        split = "" if self.split is None else f", split={self.split!r}"
        return f"BodyscanDataset({str(self.directory)!r}{split}, {len(self)} samples)"


class _ShardReader:
    """One shard kept open for random access, with its summary (chunk time index) read once."""

    def __init__(self, path: Path, file_name: str):
        self.file_name = file_name
        self.pid = os.getpid()
        self.file = open(path, "rb")
        try:
            self.reader = make_reader(self.file)
            self.reader.get_summary()  # the reader keeps it
        except Exception:
            self.file.close()
            raise

    def messages(self, topics: List[str], log_time: int) -> Iterator[Any]:
        try:
            return self.reader.iter_messages(topics=topics, starting_at=log_time, ending_before=log_time + 1)
        except TypeError:
            # mcap before 1.6 names the same bounds start_time (inclusive) and end_time (exclusive).
            return self.reader.iter_messages(topics=topics, start_time=log_time, end_time=log_time + 1)


def _sample_groups(messages: Iterator[Any], shard: Dict[str, Any]) -> Iterator[Any]:
    """Groups a shard's messages (in log-time order) into `(index, {topic: (channel, message)})` per
    sample, checking that the shard holds exactly its manifest range, each sample once, in order."""
    first, end, name = shard["first_sample"], shard["first_sample"] + shard["samples"], shard["file"]
    expected, index = first, None
    group: Dict[str, Any] = {}
    for _, channel, message in messages:
        i, rest = divmod(message.log_time, SAMPLE_PERIOD_NS)
        if rest:
            raise DatasetError(f"{name}: log time {message.log_time} ns is not a whole number of 100 ms")
        if i != index:
            if index is not None:
                yield index, group
            if i != expected or i >= end:
                raise DatasetError(f"{name}: sample {i} where sample {expected} was expected "
                                   f"(the manifest gives this shard samples {first}..{end - 1})")
            index, group, expected = i, {}, expected + 1
        if channel.topic in group:
            raise DatasetError(f"{name}: sample {i} has two {channel.topic} messages")
        group[channel.topic] = (channel, message)
    if index is not None:
        yield index, group
    if expected != end:
        raise DatasetError(f"{name}: ends at sample {expected - 1}, the manifest says {end - 1}")


def _payload(group: Dict[str, Any], topic: str, encoding: str, where: str) -> bytes:
    if topic not in group:
        raise DatasetError(f"{where}: no {topic} message")
    channel, message = group[topic]
    if channel.message_encoding != encoding:
        raise DatasetError(f"{where}: {topic} is {channel.message_encoding!r}, expected {encoding!r}")
    return message.data


def _decode_labels(data: bytes, where: str) -> Dict[str, Any]:
    try:
        labels = json.loads(data)
    except ValueError as e:
        raise DatasetError(f"{where}: labels are not JSON: {e}") from e
    if not isinstance(labels, dict):
        raise DatasetError(f"{where}: labels are not a JSON object")
    return labels


class _ScalarColumns:
    """Accumulates the scalar keys of many labels as columns (None where a label lacks the key)."""

    def __init__(self) -> None:
        self.rows = 0
        self.columns: Dict[str, List[Any]] = {}
        self.not_scalar: set = set()

    def append(self, labels: Dict[str, Any]) -> None:
        for key, value in labels.items():
            if key in self.not_scalar:
                continue
            if isinstance(value, (list, dict)):
                self.not_scalar.add(key)
                self.columns.pop(key, None)
                continue
            column = self.columns.get(key)
            if column is None:
                column = self.columns[key] = [None] * self.rows
            column.append(value)
        self.rows += 1
        for column in self.columns.values():
            if len(column) < self.rows:
                column.append(None)

    def to_arrays(self) -> Dict[str, np.ndarray]:
        return {key: _column_array(values) for key, values in self.columns.items()}


def _column_array(values: List[Any]) -> np.ndarray:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return np.array(values, dtype=bool) if len(present) == len(values) else np.array(values, dtype=object)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present) and len(present) == len(values):
        return np.array(values, dtype=np.int64)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return np.array([np.nan if v is None else v for v in values], dtype=np.float64)
    if all(isinstance(v, str) for v in present) and len(present) == len(values):
        return np.array(values, dtype=str)
    return np.array(values, dtype=object)


def _load_manifest(path: Path) -> Any:
    """The dataset directory and its manifest, after checking that the shards tile the samples."""
    directory = path.parent if path.name == "manifest.json" and path.is_file() else path
    if not directory.is_dir():
        raise DatasetError(f"{directory}: not a directory")
    manifest_path = directory / "manifest.json"
    if not manifest_path.is_file():
        raise DatasetError(f"{directory} has no manifest.json, so it is not a finished dataset; "
                           f"run `bodyscan dataset verify {directory}` after a sharded run")
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except ValueError as e:
        raise DatasetError(f"{manifest_path}: not JSON: {e}") from e
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise DatasetError(f"{manifest_path}: not a {FORMAT} manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{manifest_path}: format_version {manifest.get('format_version')}, this "
                           f"loader reads {FORMAT_VERSION}")
    missing = [k for k in ("samples", "topics", "splits", "shards") if k not in manifest]
    if missing:
        raise DatasetError(f"{manifest_path}: no {', '.join(missing)}")
    manifest["shards"] = sorted(manifest["shards"], key=lambda s: s["first_sample"])
    next_sample = 0
    for shard in manifest["shards"]:
        if shard["first_sample"] != next_sample:
            raise DatasetError(f"{manifest_path}: {shard['file']} starts at sample {shard['first_sample']}, "
                               f"expected {next_sample}")
        next_sample += shard["samples"]
    if next_sample != manifest["samples"]:
        raise DatasetError(f"{manifest_path}: the shards hold {next_sample} samples, the manifest says "
                           f"{manifest['samples']}")
    return directory, manifest
