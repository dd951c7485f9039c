"""geodem_rl: the GEOTACT retrieval task on top of geodem (in progress; see the open issues)."""

__all__: list[str] = []
