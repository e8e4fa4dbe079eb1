"""
``vt-dynamics secure``: the folder it makes, the profiles, and one clear line for bad input.

The certificates are made with the ``openssl`` command (skipped without it); that TLS really
carries the chain and keeps strangers out is ``test/system/test_tls_chain.py``.
"""

import json
import shutil
import subprocess
from xml.etree import ElementTree

import pytest
from vt_dynamics.cli.main import main
from vt_dynamics.ros.secure_setup import (init_secure_dir, load_secure_dir, parse_hosts,
                                          secure_env, server_env)
from vt_dynamics.ros.tls_profile import DISCOVERY_SERVER_PREFIX

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
needs_openssl = pytest.mark.skipif(shutil.which('openssl') is None,
                                   reason='the openssl command makes the certificates')


@pytest.mark.parametrize('text, reason', [
    ('', 'at least one host'), ('a,a', 'twice'), ('a,b/c', 'must be letters'),
    ('a,' + 'x' * 64, 'at most 63')])
def test_bad_host_lists_are_refused_with_the_reason(text, reason):
    with pytest.raises(ValueError, match=reason):
        parse_hosts(text)


@needs_openssl
def test_init_makes_a_ca_host_certificates_and_profiles(tmp_path):
    config = init_secure_dir(tmp_path / 'rig', ['a', 'b'], '10.1.2.1', 5200, days=2)
    assert config == load_secure_dir(tmp_path / 'rig') == {
        'hosts': ['a', 'b'], 'server_host': 'a', 'server_address': '10.1.2.1',
        'server_port': 5200}
    for host in 'ab':
        folder = tmp_path / 'rig' / host
        verified = subprocess.run(['openssl', 'verify', '-CAfile', str(tmp_path / 'rig/ca.crt'),
                                   str(folder / 'cert.pem')], capture_output=True, text=True)
        assert verified.returncode == 0, verified.stderr
        assert (folder / 'key.pem').stat().st_mode & 0o077 == 0
    assert (tmp_path / 'rig' / 'a' / 'server.xml').exists()
    assert not (tmp_path / 'rig' / 'b' / 'server.xml').exists()
    env = secure_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': 'x',
                      'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4', 'ROS_DOMAIN_ID': '7'},
                     tmp_path / 'rig', 'b')
    # Nothing that would add a plain transport or another discovery stays.
    assert env == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '7',
                   'FASTRTPS_DEFAULT_PROFILES_FILE': str(
                       (tmp_path / 'rig' / 'b' / 'client.xml').resolve())}
    client = ElementTree.parse(env['FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()
    text = ElementTree.tostring(client, encoding='unicode')
    assert 'CLIENT' in text and DISCOVERY_SERVER_PREFIX in text and '10.1.2.1' in text
    key = str((tmp_path / 'rig' / 'b' / 'key.pem').resolve())
    assert 'VERIFY_FAIL_IF_NO_PEER_CERT' in text and key in text
    rtps = client.find(f'.//{NS}participant/{NS}rtps')
    assert rtps.find(f'{NS}useBuiltinTransports').text == 'false'
    server = ElementTree.parse(server_env({}, tmp_path / 'rig')[
        'FASTRTPS_DEFAULT_PROFILES_FILE']).getroot()
    assert server.find(f'.//{NS}rtps/{NS}prefix').text == DISCOVERY_SERVER_PREFIX
    assert server.find(f'.//{NS}listening_ports/{NS}port').text == '5200'


@needs_openssl
def test_init_refuses_a_folder_with_a_ca(tmp_path):
    init_secure_dir(tmp_path, ['a'], '10.1.2.1', days=2)
    before = (tmp_path / 'ca.crt').read_bytes()
    with pytest.raises(ValueError, match='already has a CA'):
        init_secure_dir(tmp_path, ['a'], '10.1.2.1')
    assert (tmp_path / 'ca.crt').read_bytes() == before


@needs_openssl
def test_cli_init_env_and_errors(tmp_path, capsys):
    assert main(['secure', 'init', str(tmp_path / 'rig'), '--hosts', 'a,b',
                 '--server-address', '10.1.2.1', '--days', '2']) == 0
    assert 'discovery server: host a at 10.1.2.1:5100' in capsys.readouterr().out
    assert main(['secure', 'env', str(tmp_path / 'rig'), '--host', 'b']) == 0
    out = capsys.readouterr().out
    assert 'export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET' in out and 'unset ROS_STATIC_PEERS' in out
    for argv, message in (
            (['env', str(tmp_path / 'rig'), '--host', 'c'], "host 'c' is not one of a, b"),
            (['env', str(tmp_path / 'none'), '--host', 'a'], 'is not a secure folder'),
            (['init', str(tmp_path / 'x'), '--hosts', 'a', '--server-address', 'h',
              '--days', '0'], '--days'),
            (['init', str(tmp_path / 'y'), '--hosts', 'a', '--server-address', 'h',
              '--server-port', '70000'], 'must be in 1..65535')):
        assert main(['secure', *argv]) == 1
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and message in err, err
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'secure.json').write_text(json.dumps({'hosts': ['a']}))
    assert main(['secure', 'env', str(tmp_path / 'bad'), '--host', 'a']) == 1
    assert 'not a valid secure.json' in capsys.readouterr().err
