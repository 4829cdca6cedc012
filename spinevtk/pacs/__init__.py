"""PACS connections: DICOMweb input (:mod:`.dicomweb`) and rendered views back as Secondary Capture (:mod:`.capture`)."""

from .dicomweb import DicomwebServer, default_cache_dir, is_dicomweb_url

__all__ = ["DicomwebServer", "default_cache_dir", "is_dicomweb_url"]
