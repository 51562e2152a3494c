"""The defaults of a recorded bag: the bag writer, the recorder's parameters and a scenario's
``record`` section take them from here (a module of its own: the scenario schema must not pull in
rosbags' type stores, ~0.2 s, nor the writer's process pydantic)."""

DEFAULT_STORAGE = "mcap"          # rosbag2 storage plugin: mcap or sqlite3
DEFAULT_SEGMENT_SECONDS = 1.0     # s of wall time per closed segment file; 0: one indexed file
DEFAULT_REFUSED_KEPT = 1000       # refused stream messages of one topic kept on flight/refused (all are counted)
