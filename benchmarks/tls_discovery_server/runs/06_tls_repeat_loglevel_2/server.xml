<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
 <profiles>
  <transport_descriptors>
   <transport_descriptor>
    <transport_id>vt_tls_tcp</transport_id>
    <type>TCPv4</type>
    <listening_ports><port>5100</port></listening_ports>
    <tls>
     <private_key_file>/work/wt-tls/benchmarks/tls_discovery_server/runs/06_tls_repeat_loglevel_2/a.key</private_key_file>
     <cert_chain_file>/work/wt-tls/benchmarks/tls_discovery_server/runs/06_tls_repeat_loglevel_2/a.crt</cert_chain_file>
     <verify_file>/work/wt-tls/benchmarks/tls_discovery_server/runs/06_tls_repeat_loglevel_2/ca.crt</verify_file>
     <verify_mode><verify>VERIFY_PEER</verify><verify>VERIFY_FAIL_IF_NO_PEER_CERT</verify></verify_mode>
     <options><option>DEFAULT_WORKAROUNDS</option><option>NO_COMPRESSION</option><option>NO_SSLV2</option><option>NO_SSLV3</option></options>
     <handshake_role>DEFAULT</handshake_role>
    </tls>
   </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="vt_tls_participant" is_default_profile="true">
   <rtps>
    <prefix>44.53.00.5f.45.50.52.4f.53.49.4d.41</prefix>
    <userTransports><transport_id>vt_tls_tcp</transport_id></userTransports>
    <useBuiltinTransports>false</useBuiltinTransports>
    <builtin><discovery_config><discoveryProtocol>SERVER</discoveryProtocol></discovery_config><metatrafficUnicastLocatorList><locator><tcpv4><address>10.222.81.1</address><physical_port>5100</physical_port><port>5100</port></tcpv4></locator></metatrafficUnicastLocatorList></builtin>
   </rtps>
  </participant>
 </profiles>
</dds>
