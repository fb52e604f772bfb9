# `make run`: the node graph on a bundled sample bag, warnings echoed. `make test`: the whole suite.
# Both set up first when needed (scripts/setup.sh is idempotent and quick the second time).
VENV := .venv
# DDS stays on this machine; a domain of its own unless the caller chose one.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42

# The sample bags are rendered here (deterministic, a few seconds), not kept in git; again when
# what they are made of changes.
BAGS := bags/crossing_collision/metadata.yaml
BAG_INPUTS := scripts/make_sample_bags.sh $(wildcard msg_defs/msg/*.msg) \
	$(wildcard cyclist_state_ros/data/synth/*.py) cyclist_state_ros/data/tdcb_bag.py \
	cyclist_state_ros/data/bag.py

.PHONY: setup run test bench clean

setup:
	@bash scripts/setup.sh

$(BAGS): $(BAG_INPUTS) | setup
	bash scripts/make_sample_bags.sh

run: setup $(BAGS)
	$(VENV)/bin/cyclist-state run

test: setup $(BAGS)
	$(VENV)/bin/python -m pytest test -q -p no:cacheprovider

bench: setup
	$(VENV)/bin/cyclist-state bench --rate 10 --frames 100

clean:
	rm -rf build $(VENV) bags
