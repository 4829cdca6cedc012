"""The studies of a DICOMweb server as the table ``spinevtk info URL`` prints."""

from __future__ import annotations

from .dicomweb import DicomwebServer

__all__ = ["studies_table"]


def studies_table(url) -> str:
    """Every study on the server and, under each, its series (QIDO-RS only: nothing is fetched)."""
    server = url if isinstance(url, DicomwebServer) else DicomwebServer(url)
    lines = []
    studies = server.studies()
    for study in studies:
        uid = study["StudyInstanceUID"]
        lines.append(
            f"study {uid}  patient {study.get('PatientID', '-')}  date {study.get('StudyDate', '-')}  "
            f"{study.get('StudyDescription', '')}".rstrip()
        )
        rows = [("series", "modality", "images", "description", "SeriesInstanceUID")]
        for series in server.series(uid):
            rows.append(
                (
                    str(series.get("SeriesNumber", "-")),
                    str(series.get("Modality", "-")),
                    str(series.get("NumberOfSeriesRelatedInstances", "-")),
                    str(series.get("SeriesDescription", "")),
                    series["SeriesInstanceUID"],
                )
            )
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines += ["  " + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.append(
        f"{len(studies)} studies on {server.url}; `spinevtk info {server.url} --study UID` lists a study's "
        "series as volumes (fetching them)"
    )
    return "\n".join(lines)
