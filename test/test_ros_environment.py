"""
The ROS environment of a run of node processes, set in one place (vt-demo, vt-bench-rig).

A run is on one ``ROS_DOMAIN_ID`` (given, else 100..199 from the process id), node
processes on this machine find each other (``LOCALHOST``) and share raw frames through the
large-data Fast DDS profile; a run in one process keeps its nodes to itself (``OFF``).
"""

import os
from pathlib import Path

import pytest

from visual_tracking.demo.processes import use_ros_domain

VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'FASTRTPS_DEFAULT_PROFILES_FILE')


@pytest.fixture
def environment(monkeypatch):
    """Clear the variables a run sets; monkeypatch restores them after the test."""
    for name in VARIABLES:
        monkeypatch.delenv(name, raising=False)
    return os.environ


def test_node_processes_share_the_machine_on_the_given_domain(environment):
    assert use_ros_domain(42) == 42
    assert environment['ROS_DOMAIN_ID'] == '42'
    assert environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    profile = Path(environment['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert profile.name == 'fastdds_large_data.xml' and profile.is_file()


def test_a_profile_already_chosen_is_kept(environment):
    environment['FASTRTPS_DEFAULT_PROFILES_FILE'] = '/somewhere/mine.xml'
    use_ros_domain(42)
    assert environment['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/somewhere/mine.xml'


def test_without_a_domain_the_process_id_picks_one_and_one_process_keeps_to_itself(
        environment):
    domain = use_ros_domain(None, 'OFF')
    assert domain == 100 + os.getpid() % 100
    assert environment['ROS_DOMAIN_ID'] == str(domain)
    assert environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'OFF'
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in environment
