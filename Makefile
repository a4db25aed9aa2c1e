# Two commands do everything on a fresh Debian/Ubuntu machine:
#   make demo   system libraries + virtualenv, then composites on the built-in demo kitchen
#   make test   system libraries + virtualenv, then lint and the test suite

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out/demo
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1 libopengl0 libosmesa6 libusb-1.0-0
TEST_APT_PACKAGES := chromium
export PYOPENGL_PLATFORM ?= egl

.PHONY: demo test lint system-deps test-system-deps setup clean

# install-missing PACKAGES...: apt-get the packages not yet installed (as root), or say how
define install-missing
	@missing=$$(for p in $(1); do dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "ok installed" || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing system packages:" $$missing; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	  else \
	    echo "scene3d needs system packages; run: sudo apt-get install -y $$missing"; exit 1; \
	  fi; \
	fi
endef

system-deps:
	$(call install-missing,$(APT_PACKAGES))

# the report test screenshots the comparison page in headless Chromium
test-system-deps:
	$(call install-missing,$(APT_PACKAGES) $(TEST_APT_PACKAGES))

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0  # the CPU build where the index has it (pyproject allows <2.15)
	$(BIN)/pip install -q -e ".[dev,ray]"
	touch $@

setup: system-deps $(BIN)/.installed

demo: setup
	$(BIN)/scene3d place --scene demo_kitchen_0001 --per-image 6 --assets soda_can,mug,cereal_box,bowl,bottle --images 2 --seed 31 --out $(OUT) --overwrite
	@echo "open $(OUT)/previews/000000.jpg and $(OUT)/compare/report.html to look at the result"

lint: setup
	$(BIN)/ruff check scene3d tests tools
	$(BIN)/ruff format --check scene3d tests tools

test: test-system-deps lint
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache .hypothesis
