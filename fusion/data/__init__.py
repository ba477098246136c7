"""The ``mrfetch-dataset/1`` format: columnar container, reader, writer, validation."""
from fusion.data.dataset import Dataset, RequestIndex, Table
from fusion.data.schema import SCHEMA, DatasetError

__all__ = ["Dataset", "Table", "RequestIndex", "SCHEMA", "DatasetError"]
