# vkd20: every target installs what it needs on a fresh Debian 12 machine.
VENV     := .venv
PY       := $(VENV)/bin/python
STAMP    := $(VENV)/.installed
APT_PKGS := mesa-vulkan-drivers libvulkan1 glslang-tools spirv-tools vulkan-validationlayers \
            libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri
SUDO     := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: deps venv spv spv-if-stale render test lint fuzz mutate assets bench figures tess-sheet docs clean

deps:  ## the apt packages, installing only the missing ones
	@missing=""; for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	python3 -c 'import ensurepip, venv' 2>/dev/null || missing="$$missing python3-venv"; \
	if [ -n "$$missing" ]; then echo "installing:$$missing"; \
	  $(SUDO) apt-get update -q && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q --no-install-recommends $$missing; fi

$(STAMP): pyproject.toml | deps
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,bench,gl,hdr,draco,dask]'
	touch $@

venv: $(STAMP)

spv: $(STAMP)  ## compile every GLSL variant (derived from vkd20/effects/) with glslangValidator -V, spirv-val each, write the manifest
	$(PY) -m vkd20.frame.spirv

spv-if-stale: $(STAMP)
	$(PY) -m vkd20.frame.spirv --if-stale

render: $(STAMP) spv-if-stale  ## the default scene -> d20.png
	$(PY) -m vkd20 render

test: $(STAMP)  ## the committed SPIR-V must be current (no silent rebuild): `make spv` if this fails
	$(PY) -m vkd20.frame.spirv --check
	$(PY) -m ruff check vkd20 tests tools examples
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check vkd20 tests tools examples

fuzz: $(STAMP) spv-if-stale  ## the loaders' long fuzz run: 2000 mutated glTF, GLB and OBJ files through `vkd20 render` (about 5 min); tally in fuzz-report.tsv
	VKD20_FUZZ_EXAMPLES=$${VKD20_FUZZ_EXAMPLES:-2000} VKD20_FUZZ_REPORT=fuzz-report.tsv $(PY) -m pytest -q -p no:cacheprovider tests/test_fuzz.py

mutate: $(STAMP) spv-if-stale  ## mutation testing of the geometry, loaders and writers: lists the surviving mutants (about 30 min)
	$(PY) tools/mutate.py $(MUTATE_ARGS)

assets: $(STAMP)
	$(PY) -m vkd20 assets

bench: $(STAMP) spv-if-stale  ## the studies into ./vkd20-bench (not the committed docs)
	$(PY) -m vkd20 bench --study all

figures: $(STAMP) spv-if-stale  ## the figures into ./vkd20-figures (not the committed docs)
	$(PY) -m vkd20 figures
	$(PY) -m vkd20 tess-sheet

docs: $(STAMP) spv-if-stale  ## regenerate the committed docs/bench, docs/img and docs/*.md deliberately (about 1 h)
	$(PY) -m vkd20 bench --study all -o docs/bench
	$(PY) -m vkd20 figures -o docs/img
	$(PY) -m vkd20 tess-sheet -o docs/img/tess-sheet.png
	$(PY) -m vkd20.report.docs

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache d20.png d20.png.json tests/failures fuzz-report.tsv
