"""What goes back to a PACS: rendered views as Secondary Capture (:mod:`.capture`, stored with
:meth:`DicomwebServer.store`), and a private Orthanc server for tests and benchmarks
(:mod:`.orthanc`).

Reading from a PACS is a source like a folder: the DICOMweb client is :mod:`spinevtk.io.dicomweb`.
:class:`DicomwebServer` is exported here, its documented name (README's "DICOMweb"), both
ways: it reads a study for the readers and stores the captures back.
"""

from ..io.dicomweb import DicomwebServer, default_cache_dir, is_dicomweb_url

__all__ = ["DicomwebServer", "default_cache_dir", "is_dicomweb_url"]
