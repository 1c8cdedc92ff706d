# Sourced by .ci/install.d/ scripts: `venv_from_requirements VENV REQUIREMENTS CHECK` makes
# (or keeps) a Python virtual environment with the pinned requirements, then runs the
# Python statement CHECK in it. A stamp (a copy of the requirements) says it is up to date.
venv_from_requirements() {
    local venv=$1 req=$2 check=$3
    local stamp=$venv/.installed-requirements
    if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && cmp -s "$req" "$stamp"; then
        echo "$venv is up to date"
        return 0
    fi
    python3 -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"
    "$venv/bin/python" -c "$check"
    cp "$req" "$stamp"
}
