#!/usr/bin/env bash
# Builds the documentation site (Sphinx, furo, MyST; sources in docs/) into docs/_build/html with
# warnings as errors, then checks its internal links and anchors on the built HTML
# (scripts/check_links.py: no network, external URLs are not fetched).
#   bash scripts/build-docs.sh              # the site
#   bash scripts/build-docs.sh --rustdoc    # and the Rust core's rustdoc (warnings as errors), copied to docs/_build/html/rustdoc/
# Needs the installed package (the API pages import it: scripts/install.sh) and the docs'
# packages (sphinx, furo, myst-parser). PYTHON=... chooses the interpreter (default python3).
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
rustdoc=0
for arg in "$@"; do
    case "$arg" in
        --rustdoc) rustdoc=1 ;;
        *) echo "usage: scripts/build-docs.sh [--rustdoc]" >&2; exit 2 ;;
    esac
done
# The pages scripts/make_docs.py writes from results/ and the env's docstring are committed.
for page in docs/environment.md docs/results.md; do
    if [[ ! -f "$page" ]]; then
        echo "build-docs.sh: $page is missing: run python scripts/make_docs.py" >&2
        exit 1
    fi
done
if (( rustdoc )); then
    # Warnings as errors here too: a broken intra-doc link fails the build.
    RUSTDOCFLAGS="${RUSTDOCFLAGS:-} -D warnings" cargo doc -p thruster-biped-core --no-deps
    export THRUSTER_RUSTDOC_DIR="${CARGO_TARGET_DIR:-$PWD/target}/doc"
fi
# From scratch, so that every page is read again (each warning, every time) and no page of an
# earlier build answers a link.
rm -rf docs/_build/html docs/_build/doctrees
"$PYTHON" -m sphinx -W --keep-going -b html -d docs/_build/doctrees docs docs/_build/html
"$PYTHON" scripts/check_links.py docs/_build/html
