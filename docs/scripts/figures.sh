#!/usr/bin/env bash
# The documentation's figures: pages of the committed example reports under reports/,
# rendered as PNG into docs/figures/ (needs pdftoppm, from poppler-utils).
# Rebuild a report first with the command its page names, e.g.
#   qpguide run studies/paper_fig4.toml --jobs 2 --report reports/paper_fig4.pdf
set -euo pipefail
cd "$(dirname "$0")/../.."
page() {  # page REPORT PAGE NAME
    pdftoppm -png -r 80 -singlefile -f "$2" -l "$2" "reports/$1.pdf" "docs/figures/$3"
}
page paper_fig4 1 paper_fig4_p1     # summary: settling time of each task per law
page paper_fig4 4 paper_fig4_p4     # paths and errors, paper start, kinematic plant
page traction 1 traction_p1         # summary of the contact-physics study
page tune_paper 4 tune_paper_p4     # sigma under position priority: Pareto front
