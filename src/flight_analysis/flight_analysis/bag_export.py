"""One indexed MCAP file of a recorded flight, for viewers (Foxglove, PlotJuggler) that open a file.

A finished flight's bag is one MCAP file already; a bag that did not finish keeps its crash-safe
segments (``flight-analysis repair`` merges them in place). ``export_mcap`` copies every message
of any bag (sqlite3 ones too), in time order, into a new rosbag2 bag of one MCAP file (schemas,
chunk index and statistics written on close), with the recorder's figures (custom_data), and
returns the path of that file.
"""
from __future__ import annotations

from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from .bag_reader import bag_info


def export_mcap(bag: str | Path, out: str | Path, progress: bool = False) -> Path:
    """Bag directory ``bag`` -> a new bag directory ``out`` holding one MCAP file; -> that file."""
    bag, out = Path(bag), Path(out)
    if not (bag / "metadata.yaml").is_file():
        raise FileNotFoundError(f"{bag} is not a rosbag2 directory (no metadata.yaml)")
    if out.exists():
        raise FileExistsError(f"{out} exists already; not overwriting")
    bar = None
    with Reader(bag) as reader:
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=reader.message_count, unit="msg", desc=f"export {bag.name}", leave=False)
        writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in (bag_info(bag).get("custom_data") or {}).items():   # rosbags' Reader skips them
            writer.set_custom_data(str(key), str(value))
        writer.open()
        try:
            conns = {}
            for c in reader.connections:
                conns[c.id] = writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                                    rihs01=c.digest, offered_qos_profiles=c.ext.offered_qos_profiles)
            for i, (c, t, raw) in enumerate(reader.messages(), 1):
                writer.write(conns[c.id], t, raw)
                if bar is not None and i % 5000 == 0:
                    bar.update(5000)
            if bar is not None:
                bar.update(bar.total - bar.n)   # the last partial step: the bar ends at its total
        finally:
            writer.close()
            if bar is not None:
                bar.close()
    files = sorted(out.glob("*.mcap"))
    return files[0]
