"""``qapcorr report RESULTS_DIR``: one Markdown or HTML page of a sweep's table and figures."""

from __future__ import annotations

NAME = "report"
HELP = "render a sweep folder (qapcorr sweep --out DIR) as a Markdown or HTML page"


def add_arguments(p) -> None:
    p.add_argument("results_dir", help="folder written by 'qapcorr sweep'")
    p.add_argument("--format", choices=["md", "html"], default=None,
                   help="page format (default: from --out's suffix, else md)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="page to write (default RESULTS_DIR/report.md); figures go to "
                        "FILE_STEM_figures/ beside it")


def run(args) -> int:
    from ..studies.report import write_report

    path = write_report(args.results_dir, fmt=args.format, out=args.out)
    print(path)
    return 0
