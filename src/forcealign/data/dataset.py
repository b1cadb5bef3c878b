"""Reading a dataset folder: ``load_dataset(path)`` and the :class:`Dataset` it returns."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa

from forcealign.data.errors import DatasetError
from forcealign.data.info import DatasetInfo, read_info
from forcealign.data.plan import ORDER_SEED, random_order
from forcealign.data.schema import FEATURES
from forcealign.data.storage import read_shards


class Dataset:
    """The rows of a dataset folder's shards, in sample-id order, failed samples included.

    Rows still in the journal of an interrupted run are not shown; the next ``collect``
    into the folder moves them into a shard.
    """

    def __init__(self, folder: Path, info: DatasetInfo, table: pa.Table, subset: str | None = None):
        self.folder = folder
        self.info = info
        self.table = table
        self.subset = subset  # how a subset was drawn from the folder, None for all its rows

    @property
    def label(self) -> str:
        return str(self.folder) if self.subset is None else f"{self.folder} [{self.subset}]"

    def held_prefix(self, seed: int = ORDER_SEED) -> int:
        """How many of the first ids of the seeded order are all here: the largest subset that
        stays the same while the collection goes on (the whole set once it is complete)."""
        present = np.zeros(self.info.counts.planned, dtype=bool)
        present[self.sample_ids] = True
        missing = np.flatnonzero(~present[random_order(self.info.counts.planned, seed)])
        return int(missing[0]) if len(missing) else self.info.counts.planned

    def subset_of(self, count: int, seed: int = ORDER_SEED) -> Dataset:
        """The first ``count`` rows in the seeded random order of the plan's ids.

        Subsets of one seed are nested (the 3,000 lie inside the 10,000), and with the
        default seed they are the order ``collect`` visits the plan in, so a dataset still
        being collected already holds its first subsets. Failed rows count towards
        ``count`` (they are samples of the plan) and are dropped by training as usual.
        """
        if not 1 <= count <= len(self):
            raise DatasetError(f"subset of {count} rows: {self.folder} holds {len(self)} (need 1 <= count <= {len(self)})")
        present = np.zeros(self.info.counts.planned, dtype=bool)
        present[self.sample_ids] = True
        order = random_order(self.info.counts.planned, seed)
        chosen = np.sort(order[present[order]][:count])
        rows = np.searchsorted(self.sample_ids, chosen)
        return Dataset(self.folder, self.info, self.table.take(pa.array(rows)), f"{count} of seed-{seed} order")

    def __len__(self) -> int:
        return self.table.num_rows

    @property
    def sample_ids(self) -> np.ndarray:
        return self.table.column("sample_id").to_numpy()

    @property
    def ok_mask(self) -> np.ndarray:
        return np.array(self.table.column("status").to_pylist()) == "ok"

    def missing_ids(self) -> np.ndarray:
        """Planned ids with no row yet (an unfinished or interrupted collection)."""
        return np.setdiff1d(np.arange(self.info.counts.planned), self.sample_ids)

    @property
    def is_complete(self) -> bool:
        return len(self) == self.info.counts.planned

    def arrays(self, names: list[str], only_ok: bool = True) -> dict[str, np.ndarray]:
        """Fixed-shape columns as arrays of shape (N, *feature shape), ordered by sample id."""
        table = self.table.filter(pa.array(self.ok_mask)) if only_ok else self.table
        out = {}
        for name in names:
            feature = FEATURES.get(name)
            if feature is None:
                raise DatasetError(f"no feature {name!r}; the features are: {', '.join(FEATURES)}")
            if -1 in feature.shape:
                raise DatasetError(f"feature {name!r} varies in length per row; read it with Dataset.rows()")
            column = table.column(name).combine_chunks()
            if feature.shape:
                out[name] = column.flatten().to_numpy(zero_copy_only=False).reshape(len(column), *feature.shape)
            else:
                out[name] = column.to_numpy(zero_copy_only=False)
        return out

    def rows(self, only_ok: bool = False) -> Iterator[dict]:
        """Every row as a dict of plain Python values, failed ones too unless ``only_ok``."""
        for batch in self.table.to_batches():
            for row in batch.to_pylist():
                if not only_ok or row["status"] == "ok":
                    yield row

    def __iter__(self) -> Iterator[dict]:
        return self.rows()


def load_dataset(path: str | Path) -> Dataset:
    """Open a dataset folder; raises :class:`DatasetFormatError` naming the bad file."""
    folder = Path(path)
    info = read_info(folder)
    return Dataset(folder, info, read_shards(folder, info.counts.planned))
