"""The DDS environment: loopback profile selected under both variable names, private domains."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from unicycle_abc_ros import dds

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def test_ros_env_selects_the_loopback_profile_under_both_fast_dds_names():
    env = dds.ros_env(42, base={})
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    # Fast DDS 3.x reads FASTDDS_*, the 2.14 that Jazzy ships reads only FASTRTPS_*.
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(dds.profile_path())


def test_profile_disables_builtin_transports_and_whitelists_only_loopback():
    root = ET.parse(dds.profile_path()).getroot()
    rtps = root.find('.//f:participant[@is_default_profile="true"]/f:rtps', NS)
    assert rtps.findtext('f:useBuiltinTransports', namespaces=NS) == 'false'
    used = {t.text for t in rtps.findall('f:userTransports/f:transport_id', NS)}
    kinds = {}
    for desc in root.findall('.//f:transport_descriptor', NS):
        kinds[desc.findtext('f:transport_id', namespaces=NS)] = desc
    assert {kinds[t].findtext('f:type', namespaces=NS) for t in used} == {'UDPv4', 'SHM'}
    for t in used:
        if kinds[t].findtext('f:type', namespaces=NS) == 'UDPv4':
            assert [a.text for a in kinds[t].findall('f:interfaceWhiteList/f:address', NS)] == ['127.0.0.1']


@pytest.mark.ros
def test_a_domain_held_by_another_process_is_not_handed_out():
    with dds.acquire_domain_id() as mine:
        # Another process takes every other id it can; we must then get none of its ids.
        code = (
            'import sys, time; from unicycle_abc_ros import dds\n'
            f'held = [dds.acquire_domain_id(skip={{{mine.domain_id}}}) for _ in range(3)]\n'
            "print(' '.join(str(h.domain_id) for h in held), flush=True); time.sleep(5)"
        )
        other = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
        try:
            theirs = {int(x) for x in other.stdout.readline().split()}
            assert len(theirs) == 3 and mine.domain_id not in theirs
            got = [dds.acquire_domain_id(skip={mine.domain_id}) for _ in range(5)]
            assert not {g.domain_id for g in got} & theirs
            for g in got:
                g.release()
        finally:
            other.kill()
            other.wait(timeout=10)


def _fast_dds_errors(profile) -> str:
    """Fast DDS's own XML parser errors for ``profile``: a node started in a fresh interpreter with it."""
    code = "import rclpy; rclpy.init(); rclpy.create_node('profile_probe').destroy_node(); rclpy.shutdown()"
    with dds.acquire_domain_id() as lease:
        env = dds.ros_env(lease.domain_id)
        env['FASTDDS_DEFAULT_PROFILES_FILE'] = env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
        run = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    return '\n'.join(line for line in (run.stdout + run.stderr).splitlines() if 'XMLPARSER' in line)


@pytest.mark.ros
def test_fast_dds_parses_the_shipped_profile_without_an_error(tmp_path):
    # A profile that Fast DDS rejects is ignored with only a log line, and the node then runs on the
    # builtin transports (every interface): so a parse error is a leak, not a cosmetic problem.
    assert _fast_dds_errors(dds.profile_path()) == ''
    bad = tmp_path / 'bad.xml'
    bad.write_text(
        dds.profile_path()
        .read_text()
        .replace('<useBuiltinTransports>', '<useBuiltinTransport>', 1)
        .replace('</useBuiltinTransports>', '</useBuiltinTransport>', 1)
    )
    assert 'Error' in _fast_dds_errors(bad)  # the check sees a rejected profile
