# Two commands do everything on a fresh Debian/Ubuntu machine:
#   make demo   system libraries + virtualenv, then composites on the built-in demo kitchen
#   make test   system libraries + virtualenv, then lint and the test suite

PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out/demo
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1 libopengl0 libosmesa6 libusb-1.0-0
export PYOPENGL_PLATFORM ?= egl

.PHONY: demo test lint system-deps setup clean

system-deps:
	@missing=$$(for p in $(APT_PACKAGES); do dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "ok installed" || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing system libraries:" $$missing; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	  else \
	    echo "scene3d needs system libraries; run: sudo apt-get install -y $$missing"; exit 1; \
	  fi; \
	fi

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	touch $@

setup: system-deps $(BIN)/.installed

demo: setup
	$(BIN)/scene3d place --scene demo_kitchen_0001 --objects 6 --assets soda_can,mug,cereal_box,bowl,bottle --images 2 --seed 31 --out $(OUT) --overwrite
	@echo "open $(OUT)/previews/000000.png to look at the result"

lint: setup
	$(BIN)/ruff check scene3d tests tools
	$(BIN)/ruff format --check scene3d tests tools

test: lint
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache .hypothesis
