# `make run`: the node graph on a bundled sample bag, warnings echoed. `make test`: the whole suite.
# Both set up first when needed (scripts/setup.sh is idempotent and quick the second time).
VENV := .venv
# DDS stays on this machine; a domain of its own unless the caller chose one.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42

.PHONY: setup run test bench clean

setup:
	@bash scripts/setup.sh

run: setup
	$(VENV)/bin/cyclist-state run

test: setup
	$(VENV)/bin/python -m pytest test -q -p no:cacheprovider

bench: setup
	$(VENV)/bin/cyclist-state bench --rate 10 --frames 100

clean:
	rm -rf build $(VENV)
